#!/usr/bin/env python3
"""Side-by-side benchmark: `ra6d eval` against bop_toolkit's method in numpy + scipy.

Builds a BOP dataset with one symmetric object (an ~8,000-vertex lumpy sphere, mm),
10,000 GT instances and one estimate each (GT perturbed by a few degrees / mm), then times
  * ra6d:      `target/release/ra6d eval --errors …` (whole command: JSON, PLY, CSV
               parsing, both ADD and ADD-S for every instance, output);
  * reference: bop_toolkit's `add` and `adi` per estimate (numpy transform, a
               scipy.spatial.cKDTree built over the estimate-posed points per estimate,
               queried with the GT-posed points), timing only the metric loop.
Checks that both give the same per-instance errors, and prints the medians and the
ratio. Usage (after `cargo build --release`):

    python3 benches/eval_vs_numpy.py [--estimates 10000] [--repeats 3] [--keep DIR]
"""
import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np
from scipy import spatial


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
    ap.add_argument("--binary", default="target/release/ra6d")
    ap.add_argument("--keep", help="keep the dataset here")
    ap.add_argument("--no-reference", action="store_true", help="time ra6d only")
    a = ap.parse_args()
    rng = np.random.default_rng(0)
    pts = lumpy_sphere()
    root = a.keep or tempfile.mkdtemp(prefix="ra6d-evalbench-")
    if os.path.exists(root) and a.keep:
        shutil.rmtree(root)
    gts, ests = write_dataset(root, pts, a.estimates, rng)
    print(f"{len(pts)} vertices, {len(ests)} estimates, dataset in {root}", file=sys.stderr)

    ra6d_times = []
    for _ in range(a.repeats):
        t0 = time.perf_counter()
        subprocess.run([a.binary, "-q", "eval", "--dataset", root, "--predictions", f"{root}/predictions.csv",
                        "--errors", f"{root}/errors.csv", "--format", "json"], check=True, stdout=subprocess.DEVNULL)
        ra6d_times.append(time.perf_counter() - t0)

    if a.no_reference:
        print(json.dumps({"ra6d_s": ra6d_times, "ra6d_median_s": statistics.median(ra6d_times),
                          "threads": os.environ.get("RAYON_NUM_THREADS", "all cores")}, indent=1))
        return
    ref_times = []
    for _ in range(a.repeats):
        t0 = time.perf_counter()
        ref = [(bop_add(Re, te, R, t, pts), bop_adi(Re, te, R, t, pts)) for (R, t), (Re, te) in zip(gts, ests)]
        ref_times.append(time.perf_counter() - t0)

    rows = open(f"{root}/errors.csv").read().splitlines()[1:]
    ours = [(float(r.split(",")[3]), float(r.split(",")[4])) for r in rows]
    d_add = max(abs(x[0] - y[0]) for x, y in zip(ours, ref))
    d_adds = max(abs(x[1] - y[1]) for x, y in zip(ours, ref))
    r_med, n_med = statistics.median(ra6d_times), statistics.median(ref_times)
    result = {
        "vertices": len(pts), "estimates": len(ests), "repeats": a.repeats,
        "ra6d_s": ra6d_times, "numpy_scipy_s": ref_times,
        "ra6d_median_s": r_med, "numpy_scipy_median_s": n_med, "ratio": n_med / r_med,
        "max_abs_diff_add_mm": d_add, "max_abs_diff_adds_mm": d_adds,
        "threads": os.environ.get("RAYON_NUM_THREADS", "all cores"),
    }
    print(json.dumps(result, indent=1))
    if not a.keep:
        shutil.rmtree(root)


if __name__ == "__main__":
    main()
