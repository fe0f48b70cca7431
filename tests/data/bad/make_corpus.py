#!/usr/bin/env python3
"""Writes the bad-input corpus under tests/data/bad/ (standard library only; run from
anywhere: `python3 tests/data/bad/make_corpus.py`). Each file is broken in one way;
tests/suite/corpus.rs places it where ra6d reads that kind of file and checks that ra6d
refuses it with exit 2, one message naming the file, no panic and no output left behind.
Frames are 160x120, the size of the tests' tiny dataset.

Files that fuzzing found are kept beside these, as found, and not written here:
exr/huge_window.exr (docs/reliability.md, "Fuzzing")."""
import math
import os
import struct
import zlib

HERE = os.path.dirname(os.path.abspath(__file__))
W, H = 160, 120


def put(rel, data):
    p = os.path.join(HERE, rel)
    os.makedirs(os.path.dirname(p), exist_ok=True)
    with open(p, "wb") as f:
        f.write(data if isinstance(data, bytes) else data.encode())


# ---- PLY -------------------------------------------------------------------------
CUBE = [(x, y, z) for z in (-10, 10) for y in (-10, 10) for x in (-10, 10)]
FACES = [(0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5)]


def ply_ascii(nv=None, nf=None, verts=CUBE, faces=FACES):
    nv = len(verts) if nv is None else nv
    nf = len(faces) if nf is None else nf
    s = "ply\nformat ascii 1.0\nelement vertex %s\nproperty float x\nproperty float y\n" \
        "property float z\nelement face %s\nproperty list uchar int vertex_indices\n" \
        "end_header\n" % (nv, nf)
    s += "".join("%g %g %g\n" % v for v in verts)
    s += "".join("3 %d %d %d\n" % f for f in faces)
    return s


def ply_binary(nv, body_vertices):
    h = "ply\nformat binary_little_endian 1.0\nelement vertex %d\nproperty float x\n" \
        "property float y\nproperty float z\nend_header\n" % nv
    return h.encode() + b"".join(struct.pack("<3f", *v) for v in body_vertices)


full = ply_ascii()
put("ply/truncated.ply", full[: full.index("end_header") + 11 + 30])
put("ply/huge_vertex_count.ply", ply_binary(4_000_000_000_000, CUBE))
put("ply/empty.ply", b"")
put("ply/not_a_ply.ply", "solid cube\n  facet normal 0 0 1\nendsolid\n")
put("ply/face_index_out_of_range.ply", ply_ascii(faces=FACES + [(0, 1, 99)]))
put("ply/nan_vertex.ply", ply_ascii(verts=CUBE[:7] + [(float("nan"), 0, 0)]).replace("nan", "nan"))

# ---- BOP results CSV ---------------------------------------------------------------
HEAD = "scene_id,im_id,obj_id,score,R,t,time\n"
I3 = "1 0 0 0 1 0 0 0 1"
put("csv/empty.csv", b"")
put("csv/nan_translation.csv", HEAD + "1,0,1,1,%s,0 nan 500,0.1\n" % I3)
put("csv/inf_score.csv", HEAD + "1,0,1,inf,%s,0 0 500,0.1\n" % I3)
put("csv/not_utf8.csv", HEAD.encode() + b"1,0,1,1,\xff\xfe,0 0 500,0.1\n")
put("csv/truncated_row.csv", HEAD + "1,0,1,1,%s,0 0 500,0.1\n1,1,1,0.5,1 0 0" % I3)
put("csv/negative_ids.csv", HEAD + "-1,0,1,1,%s,0 0 500,0.1\n" % I3)

# ---- dataset JSON ------------------------------------------------------------------
GT = '{"0": [{"cam_R_m2c": [1, 0, 0, 0, 1, 0, 0, 0, 1], "cam_t_m2c": [0, 0, 500], "obj_id": 1}]}'
put("json/scene_gt_truncated.json", GT[: len(GT) // 2])
put("json/scene_gt_nan.json", GT.replace("500", "NaN"))
put("json/scene_gt_overflow.json", GT.replace("500", "1e999"))
put("json/scene_gt_wrong_type.json", GT.replace('"obj_id": 1', '"obj_id": "cube"'))
put("json/empty.json", b"")
put("json/scene_camera_without_cam_K.json", '{"0": {"depth_scale": 1.0}}')
put("json/models_info_negative_diameter.json", '{"1": {"diameter": -34.6}, "2": {"diameter": 220}}')
put("json/models_info_not_an_object.json", "[1, 2, 3]")

# ---- PNG ---------------------------------------------------------------------------
def png(width, height, bit_depth, colour, raw_rows):
    def chunk(t, d):
        return struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d) & 0xFFFFFFFF)
    ihdr = struct.pack(">IIBBBBB", width, height, bit_depth, colour, 0, 0, 0)
    raw = b"".join(b"\x00" + r for r in raw_rows)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b"")


rgb = png(W, H, 8, 2, [bytes([(x + y) % 256 for x in range(W) for _ in range(3)]) for y in range(H)])
put("png/truncated_rgb.png", rgb[: len(rgb) // 2])
put("png/depth_8bit.png", png(W, H, 8, 0, [bytes([100] * W) for _ in range(H)]))
put("png/depth_wrong_size.png", png(W // 2, H // 2, 16, 0, [struct.pack(">%dH" % (W // 2), *([500] * (W // 2))) for _ in range(H // 2)]))
put("png/empty.png", b"")
put("png/rgb_16bit_gray.png", png(W, H, 16, 0, [struct.pack(">%dH" % W, *([500] * W)) for _ in range(H)]))
put("png/bad_crc.png", rgb[:30] + bytes([rgb[30] ^ 0xFF]) + rgb[31:])

# ---- EXR (single float channel Y, uncompressed scanlines) -----------------------------
def exr(width, height, value_at):
    def attr(name, typ, data):
        return name.encode() + b"\0" + typ.encode() + b"\0" + struct.pack("<i", len(data)) + data
    ch = b"Y\0" + struct.pack("<iB3xii", 2, 0, 1, 1) + b"\0"
    box = struct.pack("<4i", 0, 0, width - 1, height - 1)
    header = b"\x76\x2f\x31\x01" + struct.pack("<i", 2)
    header += attr("channels", "chlist", ch) + attr("compression", "compression", b"\0")
    header += attr("dataWindow", "box2i", box) + attr("displayWindow", "box2i", box)
    header += attr("lineOrder", "lineOrder", b"\0") + attr("pixelAspectRatio", "float", struct.pack("<f", 1.0))
    header += attr("screenWindowCenter", "v2f", struct.pack("<2f", 0, 0)) + attr("screenWindowWidth", "float", struct.pack("<f", 1.0))
    header += b"\0"
    table_len = 8 * height
    blocks, offsets = b"", []
    start = len(header) + table_len
    for y in range(height):
        data = struct.pack("<%df" % width, *[value_at(x, y) for x in range(width)])
        offsets.append(start + len(blocks))
        blocks += struct.pack("<ii", y, len(data)) + data
    return header + struct.pack("<%dQ" % height, *offsets) + blocks


def with_one(bad):
    return lambda x, y: bad if (x, y) == (17, 9) else 0.25


put("exr/attention_nan.exr", exr(W, H, with_one(float("nan"))))
put("exr/attention_inf.exr", exr(W, H, with_one(math.inf)))
good = exr(W, H, lambda x, y: 0.25)
put("exr/truncated.exr", good[: len(good) // 3])
put("exr/attention_wrong_size.exr", exr(W // 2, H // 2, lambda x, y: 0.25))

# ---- experiment plans --------------------------------------------------------------
put("plan/not_toml.toml", "[[step]\nid = 'a'\n")
put("plan/unknown_command.toml", "[[step]]\nid = \"a\"\nrun = \"frobnicate --out {out}\"\n")
put("plan/empty.toml", b"")
put("plan/later_step.toml", "[[step]]\nid = \"a\"\nrun = \"eval --dataset {b}\"\n\n[[step]]\nid = \"b\"\nrun = \"synth --out {out} --frames 1\"\n")
put("plan/bad_utf8.toml", b"[[step]]\nid = \"\xff\"\nrun = \"synth --out {out}\"\n")
print("wrote the corpus under", HERE)
