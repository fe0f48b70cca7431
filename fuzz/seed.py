#!/usr/bin/env python3
"""Seeds fuzz/corpus/<target>/ (standard library only; run from anywhere:
`python3 fuzz/seed.py`): copies of the bad-input corpus (tests/data/bad/) and of the
sample data's small files of each kind, plus a few small valid files written here
(a sample mesh or frame is hundreds of kB; libFuzzer's inputs stay small). Files
already there (libFuzzer's own finds) are kept."""
import os
import shutil
import struct
import zlib

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
BAD = os.path.join(ROOT, "tests", "data", "bad")
SAMPLE = os.path.join(ROOT, "sample_data")
CORPUS = os.path.join(ROOT, "fuzz", "corpus")


def put(target, name, data):
    d = os.path.join(CORPUS, target)
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, name), "wb") as f:
        f.write(data if isinstance(data, bytes) else data.encode())


def copy(target, src, name=None, prefix=b""):
    with open(src, "rb") as f:
        put(target, name or os.path.basename(src), prefix + f.read())


def bad(kind):
    d = os.path.join(BAD, kind)
    return [os.path.join(d, n) for n in sorted(os.listdir(d))]


# ---- ply ---------------------------------------------------------------------------
for p in bad("ply"):
    copy("ply", p)
CUBE = [(x, y, z) for z in (-10, 10) for y in (-10, 10) for x in (-10, 10)]
FACES = [(0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 1, 5, 4)]
head = "ply\nformat %s 1.0\ncomment units mm\nelement vertex 8\nproperty float x\n" \
    "property float y\nproperty float z\nproperty float nx\nproperty float ny\n" \
    "property float nz\nproperty uchar red\nproperty uchar green\nproperty uchar blue\n" \
    "element face %d\nproperty list uchar int vertex_indices\nend_header\n"
put("ply", "cube_ascii.ply", head % ("ascii", len(FACES))
    + "".join("%g %g %g 0 0 1 200 100 50\n" % v for v in CUBE)
    + "".join("%d %s\n" % (len(f), " ".join(map(str, f))) for f in FACES))
for fmt, e in (("binary_little_endian", "<"), ("binary_big_endian", ">")):
    body = b"".join(struct.pack(e + "6f3B", *v, 0, 0, 1, 200, 100, 50) for v in CUBE)
    body += b"".join(struct.pack(e + "B%di" % len(f), len(f), *f) for f in FACES)
    put("ply", "cube_%s.ply" % fmt, (head % (fmt, len(FACES))).encode() + body)
put("ply", "cloud_double.ply", "ply\nformat ascii 1.0\nelement vertex 2\nproperty double x\n"
    "property double y\nproperty double z\nproperty float red\nproperty float green\n"
    "property float blue\nend_header\n1 2 3 0.5 0.5 0.5\n4 5 6 1 0 0\n")

# ---- results_csv -------------------------------------------------------------------
for p in bad("csv"):
    copy("results_csv", p)
for n in sorted(os.listdir(os.path.join(SAMPLE, "predictions"))):
    if n.endswith(".csv"):
        copy("results_csv", os.path.join(SAMPLE, "predictions", n))
put("results_csv", "not_a_rotation.csv",
    "scene_id,im_id,obj_id,score,R,t,time\n1,0,1,0.5,1 0 0 0 1 0 0 0 2,0 0 500,\n"
    "1,1,2,0.5,0 0 0 0 0 0 0 0 0,0 0 500,-1\n")
put("results_csv", "no_time.csv", "obj_id,im_id,scene_id,score,t,R\n1,0,1,1,0 0 1,1 0 0 0 1 0 0 0 1\n")

# ---- dataset_json: the first byte picks the reader ----------------------------------
SEL = {"scene_gt": 0, "scene_camera": 1, "scene_gt_info": 2, "models_info": 3, "keypoints": 4}
for p in bad("json"):
    n = os.path.basename(p)
    kinds = [k for k in SEL if n.startswith(k + "_")] or list(SEL)
    for k in kinds:
        copy("dataset_json", p, "%d-%s" % (SEL[k], n), bytes([SEL[k]]))
scenes = [os.path.join(SAMPLE, s, sc) for s in ("test", "train")
          for sc in sorted(os.listdir(os.path.join(SAMPLE, s)))]
for sc in scenes[:2]:
    for k in ("scene_gt", "scene_camera", "scene_gt_info"):
        copy("dataset_json", os.path.join(sc, k + ".json"),
             "%d-%s-%s.json" % (SEL[k], os.path.basename(sc), k), bytes([SEL[k]]))
for k in ("models_info", "keypoints"):
    copy("dataset_json", os.path.join(SAMPLE, "models", k + ".json"), "%d-%s.json" % (SEL[k], k),
         bytes([SEL[k]]))
put("dataset_json", "3-symmetries.json", bytes([3]) + b'{"1": {"diameter": 10, "symmetries_discrete":'
    b' [[1,0,0,0,0,1,0,0,0,0,1,0,0,0,0,1]], "symmetries_continuous": [{"axis": [0,0,1],'
    b' "offset": [0,0,0]}], "name": "a"}, "2": {"diameter": 5, "name": "a"}}')
put("dataset_json", "0-not_a_rotation.json", bytes([0]) + b'{"0": [{"cam_R_m2c": [1,0,0,0,1,0,0,0,2],'
    b' "cam_t_m2c": [0,0,500], "obj_id": 1, "extra": null}], " 7": []}')

# ---- png_depth ---------------------------------------------------------------------
for p in bad("png"):
    copy("png_depth", p)


def png(width, height, bit_depth, colour, raw_rows, interlace=0):
    def chunk(t, d):
        return struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d) & 0xFFFFFFFF)
    ihdr = struct.pack(">IIBBBBB", width, height, bit_depth, colour, 0, 0, interlace)
    raw = b"".join(b"\x00" + r for r in raw_rows)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(raw)) \
        + chunk(b"IEND", b"")


W, H = 16, 12
put("png_depth", "depth16.png", png(W, H, 16, 0, [struct.pack(">%dH" % W, *[500 + x for x in range(W)])
                                                  for _ in range(H)]))
put("png_depth", "rgb8.png", png(W, H, 8, 2, [bytes((x * 7 + c) % 256 for x in range(W) for c in range(3))
                                             for _ in range(H)]))
put("png_depth", "rgba8.png", png(W, H, 8, 6, [bytes([y, 0, 9, 255] * W) for y in range(H)]))
put("png_depth", "gray8.png", png(W, H, 8, 0, [bytes([0, 255] * (W // 2)) for _ in range(H)]))
put("png_depth", "graya8.png", png(W, H, 8, 4, [bytes(2 * W) for _ in range(H)]))
put("png_depth", "rgb16.png", png(4, 4, 16, 2, [bytes(24) for _ in range(4)]))
put("png_depth", "palette_missing_plte.png", png(4, 4, 8, 3, [bytes(4) for _ in range(4)]))
copy("png_depth", os.path.join(scenes[0], "mask_visib", sorted(os.listdir(os.path.join(scenes[0], "mask_visib")))[0]),
     "sample_mask.png")

# ---- exr ---------------------------------------------------------------------------
for p in bad("exr"):
    copy("exr", p)


def exr(width, height, value_at, ptype=2, names=(b"Y",)):
    def attr(name, typ, data):
        return name.encode() + b"\0" + typ.encode() + b"\0" + struct.pack("<i", len(data)) + data
    size = {0: 4, 1: 2, 2: 4}[ptype]
    ch = b"".join(n + b"\0" + struct.pack("<iB3xii", ptype, 0, 1, 1) for n in names) + b"\0"
    box = struct.pack("<4i", 0, 0, width - 1, height - 1)
    header = b"\x76\x2f\x31\x01" + struct.pack("<i", 2)
    header += attr("channels", "chlist", ch) + attr("compression", "compression", b"\0")
    header += attr("dataWindow", "box2i", box) + attr("displayWindow", "box2i", box)
    header += attr("lineOrder", "lineOrder", b"\0") + attr("pixelAspectRatio", "float", struct.pack("<f", 1.0))
    header += attr("screenWindowCenter", "v2f", struct.pack("<2f", 0, 0))
    header += attr("screenWindowWidth", "float", struct.pack("<f", 1.0)) + b"\0"
    fmt = {0: "I", 1: "e", 2: "f"}[ptype]
    blocks, offsets = b"", []
    start = len(header) + 8 * height
    for y in range(height):
        data = b"".join(struct.pack("<%d%s" % (width, fmt), *[value_at(x, y) for x in range(width)])
                        for _ in names)
        offsets.append(start + len(blocks))
        blocks += struct.pack("<ii", y, len(data)) + data
    return header + struct.pack("<%dQ" % height, *offsets) + blocks


put("exr", "map_f32.exr", exr(8, 6, lambda x, y: 0.1 * x + y))
put("exr", "map_f16.exr", exr(8, 6, lambda x, y: 0.5, ptype=1))
put("exr", "map_u32.exr", exr(8, 6, lambda x, y: x * y, ptype=0))
put("exr", "two_channels.exr", exr(4, 3, lambda x, y: 1.0, names=(b"A", b"B")))

# ---- plan --------------------------------------------------------------------------
for p in bad("plan"):
    copy("plan", p)
plans = os.path.join(ROOT, "docs", "plans")
for n in sorted(os.listdir(plans)):
    if n.endswith(".toml"):
        copy("plan", os.path.join(plans, n))
put("plan", "braces.toml", 'schema_version = 1\n[vars]\nseed = 3\nfast = true\nx = 1.5\n'
    '[[step]]\nid = "a"\nrun = ["synth", "--out", "{out}", "--seed", "{seed}", "{{x}}"]\n'
    'stdout = "s.txt"\nestimate_s = 1\npublish = { "r/a.txt" = "s.txt" }\n'
    '[[step]]\nid = "b"\nrun = "eval --dataset {a}/x{out}"\nnote = "n"\n')

for t in sorted(os.listdir(CORPUS)):
    print("%-13s %3d files" % (t, len(os.listdir(os.path.join(CORPUS, t)))))
