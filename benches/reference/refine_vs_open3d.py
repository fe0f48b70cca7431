#!/usr/bin/env python3
"""`ra6d refine` against Open3D's point-to-plane ICP from the same starts, on the same
scene points, in one run: ADD(-S) recall and ms per object.

1. A fresh synthetic test split (`ra6d synth --frames F --splits test --seed S`) and the
   start poses of benches/refine.py (every GT instance with visib_fract >= 0.1, turned
   8-15° about a random axis and moved 15-30 mm; seed S + 1).
2. ra6d: `ra6d refine --kernel tukey --weight none --hypotheses 0` (a local refinement,
   like the ICP it is compared with) on the clean and on the aerosol depth,
   on one thread (its sidecar's ms_per_object: the fitting time per estimate, the frame's
   decoding not counted) and on all cores (wall time of the command / estimates).
3. Open3D (one thread, OMP_NUM_THREADS=1), per estimate: the scene points ra6d fits the
   same start against (`bench_kernels refine-scenes`: the readings in the model's
   projected box widened by half, within a diameter of its depth range) and ra6d's own
   1,500 surface samples of the model (with normals) facing the camera at the start pose;
   target normals by `estimate_normals` (Open3D's default, 30 nearest); then
   `registration_icp` with TransformationEstimationPointToPlane over ra6d's schedule —
   widths c = 0.2, 0.1, 0.05 of the diameter (≥ 3 mm), 6 iterations each, correspondences
   within 2c — without a robust kernel and with TukeyLoss(k = c). Timed: building the
   clouds, the normals and the ICP; Open3D's pose is always taken (ra6d keeps its refined
   pose only where it fits the depth better).
4. `ra6d eval` scores every CSV (ADD(-S) < 0.1 d, the share of GT instances).

    python3 benches/reference/refine_vs_open3d.py --data /tmp/ra6d-ref-refine --seed 31337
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
import time  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
import refine as rb  # noqa: E402  (benches/refine.py: the start poses and the scorer)

LEVELS, MIN_WIDTH_MM, ITERATIONS = (0.2, 0.1, 0.05), 3.0, 6  # ra6d's RefineConfig::default()


def read_csv(path):
    rows = open(path).read().splitlines()
    return rows[0], [r.split(",") for r in rows[1:]]


def diameters(ds):
    info = json.load(open(os.path.join(ds, "models", "models_info.json")))
    return {int(k): v["diameter"] for k, v in info.items()}


def open3d_refine(ds, start, scenes_dir, out_plain, out_tukey):
    import open3d as o3d

    reg = o3d.pipelines.registration
    header, rows = read_csv(start)
    diam = diameters(ds)
    samples = {}
    for oid in {int(r[2]) for r in rows}:
        samples[oid] = np.fromfile(os.path.join(scenes_dir, f"samples_{oid}.bin"), dtype="<f8").reshape(-1, 6)
    raw = open(os.path.join(scenes_dir, "scenes.bin"), "rb").read()
    off, scenes = 0, []
    for _ in rows:
        n = int.from_bytes(raw[off:off + 4], "little")
        off += 4
        scenes.append(np.frombuffer(raw, dtype="<f8", count=3 * n, offset=off).reshape(-1, 3).copy())
        off += 24 * n
    outs = {"plain": [], "tukey": []}
    times = {"plain": [], "tukey": []}
    for r, scene in zip(rows, scenes):
        oid = int(r[2])
        R = np.array(r[4].split(), float).reshape(3, 3)
        t = np.array(r[5].split(), float)
        T0 = np.eye(4)
        T0[:3, :3], T0[:3, 3] = R, t
        widths = [max(lv * diam[oid], MIN_WIDTH_MM) for lv in LEVELS]
        for variant in ("plain", "tukey"):
            t0 = time.perf_counter()
            T = T0
            if len(scene) >= 3:
                p, n = samples[oid][:, :3], samples[oid][:, 3:]
                front = np.einsum("ij,ij->i", n @ R.T, p @ R.T + t) < 0
                src = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p[front]))
                tgt = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(scene))
                tgt.estimate_normals()
                for c in widths:
                    est = (reg.TransformationEstimationPointToPlane(reg.TukeyLoss(k=c)) if variant == "tukey"
                           else reg.TransformationEstimationPointToPlane())
                    T = reg.registration_icp(src, tgt, 2 * c, T, est,
                                             reg.ICPConvergenceCriteria(max_iteration=ITERATIONS)).transformation
            times[variant].append(time.perf_counter() - t0)
            Rr, tr = T[:3, :3], T[:3, 3]
            outs[variant].append(",".join(r[:4] + [" ".join(f"{v:.12g}" for v in Rr.flatten()),
                                                   " ".join(f"{v:.9g}" for v in tr)] + r[6:]))
    for variant, path in (("plain", out_plain), ("tukey", out_tukey)):
        with open(path, "w") as f:
            f.write(header + "\n" + "\n".join(outs[variant]) + "\n")
    return {v: 1000 * float(np.mean(ts)) for v, ts in times.items()}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default="/tmp/ra6d-ref-refine")
    ap.add_argument("--frames", type=int, default=15)
    ap.add_argument("--seed", type=int, default=31337)
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    ra6d, ds = C.ra6d_bin(), a.data
    if not os.path.isdir(os.path.join(ds, "test")):
        C.log(f"making {ds}")
        C.run([ra6d, "synth", "--out", ds, "--frames", str(a.frames), "--splits", "test",
               "--seed", str(a.seed), "-q"])
    start = os.path.join(ds, "start.csv")
    n = rb.perturbed(ds, "test", a.seed + 1, start)
    base, _ = rb.score(ra6d, ds, start, None)
    res = {"start": base, "estimates": n}
    for cond in ("clean", "aerosol"):
        out = os.path.join(ds, f"ra6d-{cond}.csv")
        cmd = [ra6d, "refine", "--dataset", ds, "--predictions", start, "--condition", cond,
               "--kernel", "tukey", "--weight", "none", "--hypotheses", "0", "--out", out, "-q"]
        ms1, wall2 = [], []
        for _ in range(a.repeats):
            C.run(cmd, threads=1)
            ms1.append(json.load(open(out + ".json"))["refine"]["ms_per_object"])
            wall2.append(C.run(cmd, threads=C.CORES)[0])
        acc, _ = rb.score(ra6d, ds, out, cond)
        scenes = os.path.join(ds, f"scenes-{cond}")
        C.run([C.kernels_bin(), "refine-scenes", ds, "test", cond, start, scenes])
        o3d_ms = {"plain": [], "tukey": []}
        for _ in range(a.repeats):
            ms = open3d_refine(ds, start, scenes, os.path.join(ds, f"open3d-{cond}-plain.csv"),
                               os.path.join(ds, f"open3d-{cond}-tukey.csv"))
            for k in ms:
                o3d_ms[k].append(ms[k])
        o3d_acc = {k: rb.score(ra6d, ds, os.path.join(ds, f"open3d-{cond}-{k}.csv"), cond)[0] for k in o3d_ms}
        res[cond] = {"ra6d_accuracy": acc, "ra6d_ms_1thread": ms1, "ra6d_wall_s_all_cores": wall2,
                     "open3d_accuracy": o3d_acc, "open3d_ms_1thread": o3d_ms}
        C.log(f"{cond}: {json.dumps(res[cond])}")
    print(json.dumps(res, indent=1))
    for cond in ("clean", "aerosol"):
        r = res[cond]
        m1, w2 = C.med(r["ra6d_ms_1thread"]), 1000 * C.med(r["ra6d_wall_s_all_cores"]) / n
        op, ot = C.med(r["open3d_ms_1thread"]["plain"]), C.med(r["open3d_ms_1thread"]["tukey"])
        C.emit({
            "what": f"`refine` on the {cond} depth: {n} starts 8-15° / 15-30 mm off "
                    f"(ADD(-S) {100 * base:.1f} % before), {a.frames * 4} frames, seed {a.seed}",
            "ra6d": f"{100 * r['ra6d_accuracy']:.1f} % at {m1:.2f} ms an object (1 thread); "
                    f"{w2:.2f} ms wall ({C.CORES} threads, decoding included)",
            "reference": f"Open3D point-to-plane ICP: {100 * r['open3d_accuracy']['plain']:.1f} % at {op:.2f} ms; "
                         f"with TukeyLoss: {100 * r['open3d_accuracy']['tukey']:.1f} % at {ot:.2f} ms (1 thread)",
            "ratio": f"**{op / m1:.1f}×** / {ot / m1:.1f}× the speed; "
                     f"{100 * (r['ra6d_accuracy'] - max(r['open3d_accuracy'].values())):+.1f} points of ADD(-S) "
                     f"against the better Open3D variant",
            "goal": "report (accuracy and ms)",
            "met": "—",
            "command": f"`python3 benches/reference/refine_vs_open3d.py --data {a.data} --seed {a.seed}`",
        })


if __name__ == "__main__":
    main()
