#!/usr/bin/env python3
"""A full BOP evaluation of one dataset's results: `ra6d eval --metrics ...` against
bop_toolkit's own error functions, in one run, on the same machine.

Inputs: a ra6d/BOP dataset (the test split) and a BOP results CSV of it. Times
  * ra6d: the whole `ra6d eval --metrics mssd,mspd` command (JSON, PLY, CSV, the symmetry
    transformations, every error, BOP's matching and the recalls), and the whole
    `ra6d eval --metrics bop` command (VSD as well: every estimate and GT pose rendered
    with ra6d's z-buffer rasteriser, the test depth read);
  * reference: bop_toolkit's `misc.get_symmetry_transformations` (max_sym_disc_step 0.01)
    and `pose_error.mssd` / `pose_error.mspd` on the model's vertices for every estimate
    that eval_calc_errors.py would score (per image and object the n highest-scoring
    estimates, n = the object's targets there, against each of those targets), one
    thread, the error loop only (reading the files not counted). bop_toolkit's VSD needs
    its OpenGL renderer, which this machine lacks: not timed.
Then the recalls at BOP19's thresholds (MSSD: 0.05..0.5 × diameter; MSPD: 5..50 px ×
width / 640; an estimate is correct below the threshold) of the reference's errors
against ra6d's, which must agree (the datasets here have one instance per object and
image, so BOP's greedy matching is the top estimate against that instance).

    BOP_TOOLKIT=/tmp/boptk python3 benches/reference/bop_vs_toolkit.py \
        --dataset /tmp/u91377 --predictions p.csv [--repeats 3]

bop_toolkit: `fetch github:thodan/bop_toolkit` (commit cea62d6 was used), or a clone.
"""
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _venv  # noqa: E402

if __name__ == "__main__":
    _venv.ensure()
import _common as C  # noqa: E402

C.single_thread_reference()

import argparse  # noqa: E402
import csv  # noqa: E402
import json  # noqa: E402
import time  # noqa: E402
from collections import defaultdict  # noqa: E402

import numpy as np  # noqa: E402


def ply_vertices(path):
    """x, y, z of a binary little-endian PLY's vertices (the properties before them all
    4-byte floats or 1-byte uchars, as ra6d and BOP write them)."""
    with open(path, "rb") as f:
        header, props, n = [], [], 0
        while True:
            line = f.readline().decode("ascii").strip()
            header.append(line)
            if line.startswith("element vertex"):
                n = int(line.split()[2])
                cur = props
            elif line.startswith("element"):
                cur = None
            elif line.startswith("property") and cur is not None:
                cur.append((line.split()[1], line.split()[2]))
            if line == "end_header":
                break
        assert any("binary_little_endian" in h for h in header), path
        dt = np.dtype([(name, {"float": "<f4", "uchar": "u1", "double": "<f8"}[t]) for t, name in props])
        v = np.frombuffer(f.read(n * dt.itemsize), dtype=dt, count=n)
        return np.stack([v["x"], v["y"], v["z"]], axis=1).astype(np.float64)


def load(ds, csv_path, min_visib):
    info = json.load(open(os.path.join(ds, "models", "models_info.json")))
    models = {int(k): ply_vertices(os.path.join(ds, "models", f"obj_{int(k):06d}.ply")) for k in info}
    test = os.path.join(ds, "test")
    targets = {}  # (scene, im) -> list of (obj, R, t, visib)
    cams = {}
    for sc in sorted(os.listdir(test)):
        d = os.path.join(test, sc)
        if not os.path.isdir(d):
            continue
        gt = json.load(open(os.path.join(d, "scene_gt.json")))
        gi = json.load(open(os.path.join(d, "scene_gt_info.json")))
        cam = json.load(open(os.path.join(d, "scene_camera.json")))
        for im, lst in gt.items():
            key = (int(sc), int(im))
            cams[key] = np.array(cam[im]["cam_K"], dtype=np.float64).reshape(3, 3)
            targets[key] = [
                (g["obj_id"], np.array(g["cam_R_m2c"]).reshape(3, 3), np.array(g["cam_t_m2c"]).reshape(3, 1))
                for g, i in zip(lst, gi[im]) if i["visib_fract"] >= min_visib
            ]
    ests = defaultdict(list)
    with open(csv_path) as f:
        for r in csv.DictReader(f):
            key = (int(r["scene_id"]), int(r["im_id"]))
            R = np.array([float(x) for x in r["R"].split()]).reshape(3, 3)
            t = np.array([float(x) for x in r["t"].split()]).reshape(3, 1)
            ests[(key, int(r["obj_id"]))].append((float(r["score"]), R, t))
    return info, models, targets, cams, ests


def reference(info, models, targets, cams, ests, width):
    from bop_toolkit_lib import misc, pose_error

    t0 = time.perf_counter()
    syms = {int(k): misc.get_symmetry_transformations(v, 0.01) for k, v in info.items()}
    errs = []  # (obj, diameter, mssd, mspd) per target; None without estimate
    for key, lst in targets.items():
        by_obj = defaultdict(list)
        for obj, R, t in lst:
            by_obj[obj].append((R, t))
        for obj, gts in by_obj.items():
            cand = sorted(ests.get((key, obj), []), key=lambda e: -e[0])[: len(gts)]
            for R, t in gts:
                if not cand:
                    errs.append((obj, None, None))
                    continue
                _, Re, te = cand[0]
                e1 = pose_error.mssd(Re, te, R, t, models[obj], syms[obj])
                e2 = pose_error.mspd(Re, te, R, t, cams[key], models[obj], syms[obj])
                errs.append((obj, e1, e2))
    dt = time.perf_counter() - t0
    ths_mssd = np.arange(0.05, 0.51, 0.05)
    ths_mspd = np.arange(5, 51, 5) * width / 640.0
    rec = {"mssd": [], "mspd": []}
    for th in ths_mssd:
        rec["mssd"].append(np.mean([e is not None and e < th * info[str(o)]["diameter"] for o, e, _ in errs]))
    for th in ths_mspd:
        rec["mspd"].append(np.mean([e is not None and e < th for _, _, e in errs]))
    return dt, rec, len(errs)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--dataset", required=True)
    ap.add_argument("--predictions", required=True)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--min-visib", type=float, default=0.1)
    a = ap.parse_args()
    sys.path.insert(0, os.environ.get("BOP_TOOLKIT", "/tmp/boptk"))
    ra6d = C.ra6d_bin()
    base = [ra6d, "eval", "--dataset", a.dataset, "--predictions", a.predictions, "--format", "json", "-q"]
    t_ms, t_bop = [], []
    out = None
    for _ in range(a.repeats):
        dt, out = C.run(base + ["--metrics", "mssd,mspd"], threads=C.CORES)
        t_ms.append(dt)
        t_bop.append(C.run(base + ["--metrics", "bop"], threads=C.CORES)[0])
    mine = {m["metric"]: m["recall"] for m in json.loads(out)["bop"]["metrics"]}
    info, models, targets, cams, ests = load(a.dataset, a.predictions, a.min_visib)
    # the images' width (MSPD's thresholds scale with it), from the first depth frame
    import glob
    from PIL import Image

    depth = sorted(glob.glob(os.path.join(a.dataset, "test", "*", "*depth", "*.png"))
                   + glob.glob(os.path.join(a.dataset, "test", "*", "*", "depth", "*.png")))
    width = Image.open(depth[0]).size[0]
    t_ref = []
    for _ in range(a.repeats):
        dt, rec, n = reference(info, models, targets, cams, ests, width)
        t_ref.append(dt)
    worst = max(abs(x - y) for m in ("mssd", "mspd") for x, y in zip(rec[m], mine[m]))
    n_v = {k: len(v) for k, v in models.items()}
    C.emit({
        "what": f"BOP evaluation: {n} targets of {len(targets)} images, {len(models)} objects "
                f"({min(n_v.values()):,}–{max(n_v.values()):,} vertices)",
        "ra6d": f"MSSD + MSPD, whole command: {C.fmt_s(C.med(t_ms))} ({C.runs(t_ms)}); "
                f"VSD + MSSD + MSPD (renders included): {C.fmt_s(C.med(t_bop))} ({C.runs(t_bop)}); 2 threads",
        "reference": f"bop_toolkit MSSD + MSPD error loop, 1 thread: {C.fmt_s(C.med(t_ref))} ({C.runs(t_ref)}); "
                     "VSD not run (needs OpenGL)",
        "ratio": f"**{C.med(t_ref) / C.med(t_ms):.1f}×** (MSSD + MSPD); recalls agree to {worst:.1e}",
        "goal": "report",
        "met": "—",
        "command": f"`python3 benches/reference/bop_vs_toolkit.py --dataset {a.dataset} --predictions {a.predictions}`",
    })


if __name__ == "__main__":
    main()
