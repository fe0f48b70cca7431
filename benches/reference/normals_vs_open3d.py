#!/usr/bin/env python3
"""ra6d's normal estimate (the AGP's, `ra6d::agp::normals`) against Open3D's
`estimate_normals` on the same clouds, in one run: time and agreement.

For each of the first --frames frames of a dataset split (aerosol depth by default, what
`ra6d agp` reads): ra6d computes a normal for every pixel of the depth image
(`bench_kernels normals`, one thread: normalSpeed's image-space fit to the 8 neighbours
at ±5 px, then a 3×3 median); Open3D gets the same depth back-projected (every valid
pixel, metres) and `estimate_normals` (PCA of a k-d-tree neighbourhood) with
  * radius: KDTreeSearchParamHybrid(radius = 5 px at the frame's median depth, max_nn=100),
    the footprint of ra6d's ±5 px stencil (headline);
  * k = 9: KDTreeSearchParamKNN(9), as many points as ra6d's fit (the pixel + 8);
each on one thread and on all cores (OMP_NUM_THREADS; ra6d's per-frame estimate is
single-threaded — `ra6d agp` runs frames in parallel instead). Times are the medians of
--repeats per frame, summed over the frames; building the Open3D cloud is not counted.
Agreement: the angle between ra6d's normal and Open3D's at every pixel that has both
(sign ignored: Open3D's orientation is arbitrary), median and share under 10°.

    python3 benches/reference/normals_vs_open3d.py --dataset /tmp/b [--frames 10]
"""
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _venv  # noqa: E402

if __name__ == "__main__":
    _venv.ensure()
import _common as C  # noqa: E402

import argparse  # noqa: E402
import glob  # noqa: E402
import json  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

STEP_PX = 5  # ra6d::agp::NORMAL_STEP


def frames_of(dataset, split, cond, n):
    out = []
    for scene in sorted(glob.glob(f"{dataset}/{split}/[0-9]*")):
        cams = json.load(open(f"{scene}/scene_camera.json"))
        for p in sorted(glob.glob(f"{scene}/{cond}/depth/*.png")):
            im = str(int(os.path.basename(p)[:-4]))
            out.append((p, cams[im]))
            if len(out) == n:
                return out
    return out


def open3d_worker(args):
    """Times estimate_normals on one cloud (this process's OMP_NUM_THREADS)."""
    import open3d as o3d

    xyz_path, normals_path, radius, repeats = args[0], args[1], float(args[2]), int(args[3])
    xyz = np.fromfile(xyz_path, dtype="<f8").reshape(-1, 3)
    res = {}
    for name, param in (("radius", o3d.geometry.KDTreeSearchParamHybrid(radius=radius, max_nn=100)),
                        ("k9", o3d.geometry.KDTreeSearchParamKNN(knn=9))):
        ts = []
        for _ in range(repeats):
            pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(xyz))
            t0 = time.perf_counter()
            pc.estimate_normals(search_param=param)
            ts.append(time.perf_counter() - t0)
        np.asarray(pc.normals).astype("<f4").tofile(f"{normals_path}.{name}")
        res[name] = ts
    print(json.dumps(res))


def main():
    if len(sys.argv) > 1 and sys.argv[1] == "--open3d-worker":
        return open3d_worker(sys.argv[2:])
    ap = argparse.ArgumentParser()
    ap.add_argument("--dataset", default="/tmp/b")
    ap.add_argument("--split", default="test")
    ap.add_argument("--condition", default="aerosol", choices=["aerosol", "clean"])
    ap.add_argument("--frames", type=int, default=10)
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    from PIL import Image

    tmp = tempfile.mkdtemp(prefix="ra6d-normals-")
    fr = frames_of(a.dataset, a.split, a.condition, a.frames)
    if not fr:
        sys.exit(f"no {a.condition} depth in {a.dataset}/{a.split}")
    ours = []
    o3d = {(m, th): [] for m in ("radius", "k9") for th in ("1", C.CORES)}
    angles = {"radius": [], "k9": []}
    points = 0
    for i, (path, cam) in enumerate(fr):
        K, scale = cam["cam_K"], cam.get("depth_scale", 1.0)
        fx, fy, cx, cy = K[0], K[4], K[2], K[5]
        out = f"{tmp}/n{i}.f32"
        _, o = C.run([C.kernels_bin(), "normals", path, repr(scale), repr(fx), repr(fy), repr(cx), repr(cy),
                      out, str(a.repeats)], threads=1)
        r = json.loads(o)
        ours.append(C.med(r["ms"]) / 1000)
        w, h = r["width"], r["height"]
        n_ours = np.fromfile(out, dtype="<f4").reshape(h, w, 3)
        d = np.array(Image.open(path)).astype(np.float64) * scale  # mm
        v, u = np.nonzero(d > 0)
        z = d[v, u] / 1000.0
        xyz = np.stack([(u - cx) * z / fx, (v - cy) * z / fy, z], axis=1)
        points += len(xyz)
        xyz.astype("<f8").tofile(f"{tmp}/xyz{i}.f64")
        radius = STEP_PX * float(np.median(z)) / fx
        for th in ("1", C.CORES):
            _, o = C.run([sys.executable, os.path.abspath(__file__), "--open3d-worker", f"{tmp}/xyz{i}.f64",
                          f"{tmp}/o3d{i}", repr(radius), str(a.repeats)], threads=th)
            t = json.loads(o)
            for m in ("radius", "k9"):
                o3d[(m, th)].append(C.med(t[m]))
        has = np.any(n_ours[v, u] != 0, axis=1)
        for m in ("radius", "k9"):
            n3 = np.fromfile(f"{tmp}/o3d{i}.{m}", dtype="<f4").reshape(-1, 3)
            cos = np.abs(np.sum(n_ours[v, u][has] * n3[has], axis=1))
            angles[m].append(np.degrees(np.arccos(np.clip(cos, 0, 1))))
        C.log(f"frame {i}: {len(xyz)} points, ra6d {ours[-1] * 1e3:.1f} ms, Open3D radius "
              f"{o3d[('radius', '1')][-1] * 1e3:.0f} ms, k=9 {o3d[('k9', '1')][-1] * 1e3:.0f} ms (1 thread)")
    t_ours = sum(ours)
    tot = {k: sum(v) for k, v in o3d.items()}
    agree = {}
    for m in angles:
        ang = np.concatenate(angles[m])
        agree[m] = {"median_deg": float(np.median(ang)), "under_10deg": float(np.mean(ang < 10))}
    print(json.dumps({"frames": len(fr), "points": points, "ra6d_s": t_ours,
                      "open3d_s": {f"{m}/{th}": s for (m, th), s in tot.items()}, "agreement": agree}, indent=1))
    per = lambda s: f"{1000 * s / len(fr):.1f} ms"  # noqa: E731
    C.emit({
        "what": f"normals (the AGP's): {len(fr)} {a.condition} depth frames of 640×480, "
                f"{points / len(fr):,.0f} valid points each",
        "ra6d": f"{per(t_ours)} a frame (every pixel, 1 thread)",
        "reference": f"Open3D `estimate_normals`, radius 5 px at the median depth: {per(tot[('radius', '1')])} "
                     f"(1 thread), {per(tot[('radius', C.CORES)])} ({C.CORES}); k = 9: "
                     f"{per(tot[('k9', '1')])} (1 thread), {per(tot[('k9', C.CORES)])} ({C.CORES})",
        "ratio": f"**{tot[('radius', '1')] / t_ours:.1f}×** (radius, 1 thread each), "
                 f"{tot[('radius', C.CORES)] / t_ours:.1f}× (Open3D on {C.CORES}); k = 9: "
                 f"{tot[('k9', '1')] / t_ours:.1f}×, {tot[('k9', C.CORES)] / t_ours:.1f}×. Agreement: "
                 f"median angle {agree['radius']['median_deg']:.1f}° (radius), "
                 f"{agree['k9']['median_deg']:.1f}° (k = 9); under 10°: "
                 f"{100 * agree['radius']['under_10deg']:.0f} %, {100 * agree['k9']['under_10deg']:.0f} %",
        "goal": "≥ 1×",
        "met": "yes" if min(tot[('radius', C.CORES)], tot[('k9', C.CORES)]) >= t_ours else "no",
        "command": f"`python3 benches/reference/normals_vs_open3d.py --dataset {a.dataset} --frames {a.frames}`",
    })


if __name__ == "__main__":
    main()
