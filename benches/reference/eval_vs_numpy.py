#!/usr/bin/env python3
"""Side-by-side benchmark: `ra6d eval` against bop_toolkit's method in numpy + scipy.

Builds a BOP dataset with one symmetric object (an ~8,000-vertex lumpy sphere, mm),
10,000 GT instances and one estimate each (GT perturbed by a few degrees / mm), then, in
one run, times
  * ra6d:      `target/release/ra6d eval --errors …` (whole command: JSON, PLY, CSV
               parsing, both ADD and ADD-S for every instance, output), on all cores and
               on one (RAYON_NUM_THREADS=1);
  * reference: bop_toolkit's `add` and `adi` per estimate (numpy transform, a
               scipy.spatial.cKDTree built over the estimate-posed points per estimate,
               queried with the GT-posed points), one thread, timing only the metric loop.
Checks that both give the same per-instance errors, and prints the medians and the
ratios (and a ROW line for run_all.sh). Installs its own numpy/scipy (setup.sh). Usage
(after `cargo build --release`):

    python3 benches/reference/eval_vs_numpy.py [--estimates 10000] [--repeats 3] [--keep DIR]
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
import json  # noqa: E402
import shutil  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
from scipy import spatial  # noqa: E402


def lumpy_sphere(n_lat=90, n_lon=90, r=80.0):
    verts = []
    for i in range(n_lat):
        th = np.pi * (i + 0.5) / n_lat
        for j in range(n_lon):
            ph = 2 * np.pi * j / n_lon
            rr = r * (1 + 0.15 * np.sin(3 * th) * np.cos(4 * ph) + 0.05 * np.cos(7 * ph))
            verts.append([rr * np.sin(th) * np.cos(ph), rr * np.sin(th) * np.sin(ph), 1.3 * rr * np.cos(th)])
    return np.asarray(verts, dtype=np.float32).astype(np.float64)


def rot(axis, angle):
    axis = axis / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def write_dataset(root, pts, n_est, rng):
    os.makedirs(f"{root}/models")
    header = (
        "ply\nformat binary_little_endian 1.0\n"
        f"element vertex {len(pts)}\nproperty float x\nproperty float y\nproperty float z\nend_header\n"
    )
    with open(f"{root}/models/obj_000001.ply", "wb") as f:
        f.write(header.encode())
        f.write(pts.astype("<f4").tobytes())
    diam = float(spatial.distance.pdist(pts).max())
    info = {"1": {"diameter": diam, "min_x": 0, "min_y": 0, "min_z": 0, "size_x": 0, "size_y": 0, "size_z": 0,
                  "symmetries_continuous": [{"axis": [0, 0, 1], "offset": [0, 0, 0]}], "name": "lumpy"}}
    json.dump(info, open(f"{root}/models/models_info.json", "w"))
    per_scene = 100
    gts, ests = [], []
    for s in range(n_est // per_scene):
        scene = {}
        for im in range(per_scene):
            R = rot(rng.normal(size=3), rng.uniform(0, np.pi))
            t = np.array([rng.uniform(-100, 100), rng.uniform(-100, 100), rng.uniform(500, 1000)])
            Re = rot(rng.normal(size=3), np.deg2rad(rng.uniform(0, 8))) @ R
            te = t + rng.normal(scale=6.0, size=3)
            scene[str(im)] = [{"cam_R_m2c": R.flatten().tolist(), "cam_t_m2c": t.tolist(), "obj_id": 1}]
            gts.append((R, t))
            ests.append((s + 1, im, Re, te))
        os.makedirs(f"{root}/test/{s + 1:06d}")
        json.dump(scene, open(f"{root}/test/{s + 1:06d}/scene_gt.json", "w"))
    with open(f"{root}/predictions.csv", "w") as f:
        f.write("scene_id,im_id,obj_id,score,R,t,time\n")
        for (s, im, Re, te) in ests:
            f.write(f"{s},{im},1,1,{' '.join(repr(float(v)) for v in Re.flatten())},"
                    f"{' '.join(repr(float(v)) for v in te)},-1\n")
    # the reference reads back the same decimal strings ra6d parses
    ests_parsed = []
    for line in open(f"{root}/predictions.csv").read().splitlines()[1:]:
        c = line.split(",")
        ests_parsed.append((np.array(c[4].split(), float).reshape(3, 3), np.array(c[5].split(), float)))
    return gts, ests_parsed


def transform_pts_Rt(pts, R, t):
    return (R.dot(pts.T) + t.reshape((3, 1))).T


def bop_add(R_est, t_est, R_gt, t_gt, pts):
    pts_est = transform_pts_Rt(pts, R_est, t_est)
    pts_gt = transform_pts_Rt(pts, R_gt, t_gt)
    return np.linalg.norm(pts_est - pts_gt, axis=1).mean()


def bop_adi(R_est, t_est, R_gt, t_gt, pts):
    pts_est = transform_pts_Rt(pts, R_est, t_est)
    pts_gt = transform_pts_Rt(pts, R_gt, t_gt)
    nn_index = spatial.cKDTree(pts_est)
    nn_dists, _ = nn_index.query(pts_gt, k=1)
    return nn_dists.mean()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--estimates", type=int, default=10000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--binary", default=C.ra6d_bin())
    ap.add_argument("--keep", help="keep the dataset here")
    ap.add_argument("--no-reference", action="store_true", help="time ra6d only")
    a = ap.parse_args()
    rng = np.random.default_rng(0)
    pts = lumpy_sphere()
    root = a.keep or tempfile.mkdtemp(prefix="ra6d-evalbench-")
    if os.path.exists(root) and a.keep:
        shutil.rmtree(root)
    gts, ests = write_dataset(root, pts, a.estimates, rng)
    C.log(f"{len(pts)} vertices, {len(ests)} estimates, dataset in {root}")

    cmd = [a.binary, "-q", "eval", "--dataset", root, "--predictions", f"{root}/predictions.csv",
           "--errors", f"{root}/errors.csv", "--format", "json"]
    ra6d_times = {C.CORES: [], "1": []}
    for _ in range(a.repeats):
        for th in ra6d_times:
            ra6d_times[th].append(C.run(cmd, threads=th)[0])
    C.log(f"ra6d eval: {ra6d_times}")
    if a.no_reference:
        print(json.dumps({"ra6d_s": ra6d_times}, indent=1))
        return
    ref_times = []
    for _ in range(a.repeats):
        t0 = time.perf_counter()
        ref = [(bop_add(Re, te, R, t, pts), bop_adi(Re, te, R, t, pts)) for (R, t), (Re, te) in zip(gts, ests)]
        ref_times.append(time.perf_counter() - t0)
        C.log(f"numpy + scipy: {ref_times[-1]:.1f} s")

    rows = open(f"{root}/errors.csv").read().splitlines()[1:]
    ours = [(float(r.split(",")[3]), float(r.split(",")[4])) for r in rows]
    d_add = max(abs(x[0] - y[0]) for x, y in zip(ours, ref))
    d_adds = max(abs(x[1] - y[1]) for x, y in zip(ours, ref))
    r2, r1, n_med = C.med(ra6d_times[C.CORES]), C.med(ra6d_times["1"]), C.med(ref_times)
    result = {
        "vertices": len(pts), "estimates": len(ests), "repeats": a.repeats,
        "ra6d_s": ra6d_times, "numpy_scipy_s": ref_times,
        "ratio_all_cores": n_med / r2, "ratio_one_thread": n_med / r1,
        "max_abs_diff_add_mm": d_add, "max_abs_diff_adds_mm": d_adds,
    }
    print(json.dumps(result, indent=1))
    C.emit({
        "what": f"`eval`: ADD + ADD-S of {len(ests):,} estimates, {len(pts):,}-vertex mesh",
        "ra6d": f"{C.fmt_s(r2)} ({C.CORES} threads; {C.runs(ra6d_times[C.CORES])}); "
                f"{C.fmt_s(r1)} (1 thread; {C.runs(ra6d_times['1'])})",
        "reference": f"numpy + scipy cKDTree, 1 thread: {C.fmt_s(n_med)} ({C.runs(ref_times)})",
        "ratio": f"**{n_med / r2:.1f}×** ({C.CORES} threads), {n_med / r1:.1f}× (1 thread); "
                 f"errors agree to {max(d_add, d_adds):.1e} mm",
        "goal": "≥ 20×",
        "met": "yes" if n_med / r2 >= 20 else "no",
        "command": f"`python3 benches/reference/eval_vs_numpy.py --estimates {a.estimates} --repeats {a.repeats}`",
    })
    if not a.keep:
        shutil.rmtree(root)


if __name__ == "__main__":
    main()
