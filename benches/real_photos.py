#!/usr/bin/env python3
"""Dehazing quality of ra6d on REAL photographs under the textbook fog model.

Requirements: Python 3.11, numpy, scikit-image 0.26 (``pip install scikit-image``; it
brings numpy, scipy and imageio, which this script also uses) and a built ``ra6d``
(``cargo build --release`` gives ``target/release/ra6d``). No network access, no
randomness: the same inputs give the same numbers.

Photographs (all bundled with scikit-image, real scenes only):

* ``motorcycle`` -- ``skimage.data.stereo_motorcycle()`` left image, Middlebury 2014
  "Motorcycle" (741x500, the benchmark's images box-downscaled by 4 with
  ``downscale_local_mean``). REAL depth from its ground-truth disparity with the
  calibration scaled by 1/4 as the skimage docstring gives it: f = 3979.911/4 =
  994.978 px, cx = 1244.772/4 = 311.193, cy = 1019.507/4 = 254.877, doffs =
  124.343/4 = 31.086 px, baseline 193.001 mm; Z = baseline*f/(d + doffs) mm
  (2.11-5.02 m). Non-finite disparities (7.3 % of the pixels) are holes: 0 in the depth
  PNG; for the fog they take the depth of the nearest valid pixel
  (``scipy.ndimage.distance_transform_edt``).
* ``astronaut`` (512x512), ``chelsea`` (451x300), ``coffee`` (600x400), ``rocket``
  (640x427): no depth, so a DRAWN depth, constant along rows: a ground plane receding
  from the bottom row to the horizon, clamped by a far wall::

      y   = v / (H - 1)                     (0 top row, 1 bottom row)
      d(v) = min(Z_WALL, Z_NEAR * (1 - Y_H) / (y - Y_H))   for y > Y_H
      d(v) = Z_WALL                                        for y <= Y_H
      Z_NEAR = 1.2 m (bottom row), Y_H = 0.35 (horizon), Z_WALL = 4.0 m

  (the wall is reached at y = 0.51). cam_K for these: f = W px, principal point at
  ((W-1)/2, (H-1)/2).
  Left out: ``cat`` (the same photo as chelsea), ``hubble_deep_field`` (astronomy),
  ``immunohistochemistry`` and ``retina`` (microscopy / fundus), ``colorwheel`` and
  ``logo`` (synthetic), the grey-scale images, and the right motorcycle view (same scene).

Fog (textbook, Koschmieder): I = J*t + A*(1 - t), t = exp(-beta*d), d in metres, J the
photo as display values in [0, 1] (no linearisation), A = 0.9 grey on all channels, I
quantised to 8 bit as floor(255*I + 0.5). Three densities per photo: beta (1/m) solved
by bisection so that the mean of t over the image is 0.7, 0.5 and 0.3 (splits
``t070``, ``t050``, ``t030``); the beta values are printed and written to the JSON.

Methods: raw (the foggy image), ``ra6d dehaze --method dcp``, ``--method cap`` and
``--method net --model DIR`` (default: the shipped dehazer ``sample_data/models/ra6d/
dehaze``). Metrics: PSNR (dB, all RGB values, peak 255) and SSIM on luminance
Y = 0.299 R + 0.587 G + 0.114 B, 11x11 Gaussian sigma 1.5 applied separably with the
weights renormalised at the border, K1 0.01, K2 0.03, L 255 -- a transcription of
src/metrics/image.rs. Every number is computed here from the PNGs on disk AND read
from ``ra6d quality --format json``; the largest difference is reported.

Resolutions: ``full`` (as skimage gives the photos) and ``net`` (what the pose pipeline
dehazes: the ``cpu`` preset's image_scale 0.25, i.e. src/nn/data.rs ``network_image``:
an integer 4x4 box average of the 8-bit full-resolution PNG, (sum + 8) // 16, size
floor(W/4) x floor(H/4), applied to the clean AND to the already-quantised foggy PNG,
exactly as ``load_views`` does before dehazing). The small dataset's depth is the full
depth sampled at every 4th pixel, cam_K scaled (fx/4, (cx+0.5)/4-0.5); neither is used
by dehaze or quality.

ra6d is run on tiny paired BOP datasets written under --out: one scene per photo
(scene id = object id = 1..5, object name = photo name, so ``ra6d quality`` reports per
photo), one split per density, one frame (im 0) with one dummy GT instance, and a
tetrahedron mesh whose diameter matches models_info.json so that ``ra6d validate``
passes.

Second part (``fog``): the motorcycle alone written as a PLAIN BOP dataset (rgb/, depth/
in the scene folder) and turned into a paired one by ``ra6d fog --dataset PLAIN --out
PAIRED --seed 0``; the same four methods are scored on every split/frame it writes, at
both resolutions. Skipped, with the reason, when ``ra6d fog --help`` fails.

Usage::

    python3 benches/real_photos.py [--ra6d target/release/ra6d] \\
        [--model sample_data/models/dehaze] [--out /tmp/ra6d-real-photos] \\
        [--format markdown|json] [--skip-fog]

stdout: markdown tables (or the JSON with --format json); OUT/results.json always.
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent

A_GREY = 0.9
TARGET_T = (0.7, 0.5, 0.3)
Z_NEAR, Y_HORIZON, Z_WALL = 1.2, 0.35, 4.0
NET_FACTOR = 4  # 1 / image_scale of the `cpu` preset (src/nn/config.rs)
METHODS = ("raw", "dcp", "cap", "net")

# Middlebury 2014 Motorcycle, calibration of the skimage (1/4) images.
MB_F, MB_CX, MB_CY, MB_DOFFS, MB_BASELINE = 994.978, 311.193, 254.877, 31.086, 193.001


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def split_name(t: float) -> str:
    return f"t{round(t * 100):03d}"


# ----------------------------------------------------------------------------- metrics
def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2)
    return math.inf if mse == 0 else 10.0 * math.log10(255.0 * 255.0 / mse)


def _kernel() -> np.ndarray:
    i = np.arange(-5, 6, dtype=np.float64)
    k = np.exp(-(i * i) / (2.0 * 1.5 * 1.5))
    return k / k.sum()


def _blur_axis(x: np.ndarray, axis: int) -> np.ndarray:
    """One pass of src/metrics/image.rs gaussian_blur: zero-padded, divided by the sum
    of the in-bounds weights."""
    k = _kernel()
    n = x.shape[axis]
    pad = [(0, 0), (0, 0)]
    pad[axis] = (5, 5)
    xp = np.pad(x, pad)
    ones = np.pad(np.ones(n), (5, 5))
    acc = np.zeros_like(x)
    wsum = np.zeros(n)
    for j, kv in enumerate(k):
        sl = [slice(None), slice(None)]
        sl[axis] = slice(j, j + n)
        acc += kv * xp[tuple(sl)]
        wsum += kv * ones[j : j + n]
    shape = [1, 1]
    shape[axis] = n
    return acc / wsum.reshape(shape)


def _blur(x: np.ndarray) -> np.ndarray:
    return _blur_axis(_blur_axis(x, 1), 0)  # horizontal, then vertical


def ssim(a: np.ndarray, b: np.ndarray) -> float:
    def lum(img: np.ndarray) -> np.ndarray:
        f = img.astype(np.float64)
        return 0.299 * f[..., 0] + 0.587 * f[..., 1] + 0.114 * f[..., 2]

    x, z = lum(a), lum(b)
    c1, c2 = (0.01 * 255.0) ** 2, (0.03 * 255.0) ** 2
    mx, mz = _blur(x), _blur(z)
    vx = _blur(x * x) - mx * mx
    vz = _blur(z * z) - mz * mz
    cxz = _blur(x * z) - mx * mz
    s = ((2 * mx * mz + c1) * (2 * cxz + c2)) / ((mx * mx + mz * mz + c1) * (vx + vz + c2))
    return float(s.mean())


# ----------------------------------------------------------------------------- images
def box_downscale(img: np.ndarray, f: int) -> np.ndarray:
    """src/report/sheet.rs downscale (what nn::data::network_image calls)."""
    h, w = img.shape[0] // f, img.shape[1] // f
    a = img[: h * f, : w * f].astype(np.uint32)
    a = a.reshape(h, f, w, f, *img.shape[2:]).sum(axis=(1, 3))
    n = f * f
    return ((a + n // 2) // n).astype(np.uint8)


def fog(clean: np.ndarray, depth_m: np.ndarray, beta: float) -> np.ndarray:
    j = clean.astype(np.float64) / 255.0
    t = np.exp(-beta * depth_m)[..., None]
    i = j * t + A_GREY * (1.0 - t)
    return np.clip(np.floor(255.0 * i + 0.5), 0, 255).astype(np.uint8)


def solve_beta(depth_m: np.ndarray, mean_t: float) -> float:
    lo, hi = 0.0, 50.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if np.exp(-mid * depth_m).mean() > mean_t:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def drawn_depth(h: int, w: int) -> np.ndarray:
    y = np.arange(h, dtype=np.float64) / (h - 1)
    d = np.full(h, Z_WALL)
    below = y > Y_HORIZON
    d[below] = np.minimum(Z_WALL, Z_NEAR * (1 - Y_HORIZON) / (y[below] - Y_HORIZON))
    return np.repeat(d[:, None], w, axis=1)


def load_photos() -> list[dict]:
    from scipy import ndimage
    from skimage import data

    photos = []
    left, _right, disp = data.stereo_motorcycle()
    valid = np.isfinite(disp) & (disp > -MB_DOFFS)
    z_mm = np.where(valid, MB_BASELINE * MB_F / (np.where(valid, disp, 0) + MB_DOFFS), 0.0)
    idx = ndimage.distance_transform_edt(~valid, return_distances=False, return_indices=True)
    filled_mm = z_mm[idx[0], idx[1]]
    photos.append(
        {
            "name": "motorcycle",
            "clean": left,
            "depth_m": filled_mm / 1000.0,
            "depth_png": np.where(valid, np.round(z_mm), 0).astype(np.uint16),
            "cam_K": [MB_F, 0.0, MB_CX, 0.0, MB_F, MB_CY, 0.0, 0.0, 1.0],
            "depth_kind": "real (Middlebury 2014 GT disparity; "
            f"{100 * (1 - valid.mean()):.1f} % holes, nearest-filled for the fog)",
        }
    )
    for name in ("astronaut", "chelsea", "coffee", "rocket"):
        img = getattr(data, name)()
        h, w = img.shape[:2]
        d = drawn_depth(h, w)
        photos.append(
            {
                "name": name,
                "clean": img,
                "depth_m": d,
                "depth_png": np.round(d * 1000).astype(np.uint16),
                "cam_K": [float(w), 0.0, (w - 1) / 2, 0.0, float(w), (h - 1) / 2, 0.0, 0.0, 1.0],
                "depth_kind": "drawn (ground plane 1.2 m -> horizon y=0.35, wall 4.0 m)",
            }
        )
    for p in photos:
        p["depth_range_m"] = [float(p["depth_m"].min()), float(p["depth_m"].max())]
    return photos


# ----------------------------------------------------------------------------- datasets
def write_json(path: Path, obj) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(obj, indent=1) + "\n")


def write_png(path: Path, arr: np.ndarray) -> None:
    import imageio.v3 as iio

    path.parent.mkdir(parents=True, exist_ok=True)
    iio.imwrite(path, arr)


def read_png(path: Path) -> np.ndarray:
    import imageio.v3 as iio

    a = iio.imread(path)
    if a.ndim == 2:
        a = np.repeat(a[..., None], 3, axis=2)
    return a[..., :3]


TETRA_MM = 50.0  # regular tetrahedron, edge = diameter 50 mm


def write_models(root: Path, names: list[str]) -> None:
    s = TETRA_MM / (2 * math.sqrt(2))  # vertices (±s, ±s, ±s), even sign count
    verts = [(s, s, s), (s, -s, -s), (-s, s, -s), (-s, -s, s)]
    faces = [(0, 1, 2), (0, 3, 1), (0, 2, 3), (1, 3, 2)]
    info = {}
    for i, name in enumerate(names, start=1):
        ply = ["ply", "format ascii 1.0", "comment real_photos.py dummy object", "element vertex 4",
               "property float x", "property float y", "property float z", "element face 4",
               "property list uchar int vertex_indices", "end_header"]
        ply += [f"{x} {y} {z}" for x, y, z in verts] + [f"3 {a} {b} {c}" for a, b, c in faces]
        (root / "models").mkdir(parents=True, exist_ok=True)
        (root / "models" / f"obj_{i:06d}.ply").write_text("\n".join(ply) + "\n")
        info[str(i)] = {"diameter": TETRA_MM, "min_x": -s, "min_y": -s, "min_z": -s,
                        "size_x": 2 * s, "size_y": 2 * s, "size_z": 2 * s, "name": name}
    write_json(root / "models" / "models_info.json", info)


def gt_entry(obj_id: int) -> dict:
    return {"cam_R_m2c": [1, 0, 0, 0, 1, 0, 0, 0, 1], "cam_t_m2c": [0.0, 0.0, 1000.0],
            "obj_id": obj_id}


def build_paired(root: Path, photos: list[dict], foggy: dict) -> None:
    if root.exists():
        shutil.rmtree(root)
    write_models(root, [p["name"] for p in photos])
    for t in TARGET_T:
        for i, p in enumerate(photos, start=1):
            sc = root / split_name(t) / f"{i:06d}"
            write_json(sc / "scene_camera.json", {"0": {"cam_K": p["cam_K"], "depth_scale": 1.0}})
            write_json(sc / "scene_gt.json", {"0": [gt_entry(i)]})
            for cond, img in (("clean", p["clean"]), ("aerosol", foggy[(p["name"], t)])):
                write_png(sc / cond / "rgb" / "000000.png", img)
                write_png(sc / cond / "depth" / "000000.png", p["depth_png"])


def downscale_dataset(src: Path, dst: Path, f: int) -> None:
    """The `net` resolution copy of a paired dataset: rgb box-downscaled from the 8-bit
    PNGs as ra6d's network_image does, depth sampled, cam_K scaled."""
    if dst.exists():
        shutil.rmtree(dst)
    shutil.copytree(src / "models", dst / "models")
    for cam in sorted(src.glob("*/*/scene_camera.json")):
        sc = cam.parent
        out = dst / sc.relative_to(src)
        cams = json.loads(cam.read_text())
        for e in cams.values():
            k = e["cam_K"]
            e["cam_K"] = [k[0] / f, k[1] / f, (k[2] + 0.5) / f - 0.5,
                          0.0, k[4] / f, (k[5] + 0.5) / f - 0.5, 0.0, 0.0, 1.0]
        write_json(out / "scene_camera.json", cams)
        shutil.copy(sc / "scene_gt.json", out / "scene_gt.json")
        for cond in ("clean", "aerosol"):
            for png in sorted((sc / cond / "rgb").glob("*.png")):
                write_png(out / cond / "rgb" / png.name, box_downscale(read_png(png), f))
            for png in sorted((sc / cond / "depth").glob("*.png")):
                import imageio.v3 as iio

                d = iio.imread(png)
                h, w = d.shape[0] // f, d.shape[1] // f
                write_png(out / cond / "depth" / png.name, d[: h * f : f, : w * f : f].copy())


def build_plain(root: Path, p: dict) -> None:
    if root.exists():
        shutil.rmtree(root)
    write_models(root, [p["name"]])
    sc = root / "test" / "000001"
    write_json(sc / "scene_camera.json", {"0": {"cam_K": p["cam_K"], "depth_scale": 1.0}})
    write_json(sc / "scene_gt.json", {"0": [gt_entry(1)]})
    write_png(sc / "rgb" / "000000.png", p["clean"])
    write_png(sc / "depth" / "000000.png", p["depth_png"])


# ----------------------------------------------------------------------------- ra6d
class Ra6d:
    def __init__(self, exe: Path):
        self.exe = exe
        self.problems: list[str] = []

    def run(self, *args: str, check: bool = True) -> subprocess.CompletedProcess:
        cmd = [str(self.exe), *args]
        r = subprocess.run(cmd, capture_output=True, text=True)
        if check and r.returncode != 0:
            msg = f"`{' '.join(cmd)}` exited {r.returncode}: {r.stderr.strip()[-2000:]}"
            self.problems.append(msg)
            raise RuntimeError(msg)
        return r


def frames_of(ds: Path, split: str) -> list[tuple[Path, int, int]]:
    """(scene dir, im_id, first obj_id) of every frame with GT, as `ra6d quality`."""
    out = []
    for sc in sorted(p for p in (ds / split).iterdir() if p.is_dir() and p.name.isdigit()):
        cams = json.loads((sc / "scene_camera.json").read_text())
        gt_path = sc / "scene_gt.json"
        gt = json.loads(gt_path.read_text()) if gt_path.exists() else {}
        for im in sorted(int(k) for k in cams):
            objs = gt.get(str(im), [])
            if objs:
                out.append((sc, im, int(objs[0]["obj_id"])))
    return out


def splits_of(ds: Path) -> list[str]:
    return sorted(p.name for p in ds.iterdir()
                  if p.is_dir() and p.name != "models"
                  and any(q.is_dir() and q.name.isdigit() for q in p.iterdir()))


def score_dataset(ra6d: Ra6d, ds: Path, model: Path | None, keep: Path) -> tuple[list[dict], dict]:
    """Scores every method on every split of a paired dataset. Returns one record per
    (split, photo, method) -- Python metrics averaged over the photo's frames, next to
    `ra6d quality`'s -- and dehaze wall times per method."""
    names = {int(k): v.get("name", f"obj_{int(k):06d}")
             for k, v in json.loads((ds / "models" / "models_info.json").read_text()).items()}
    records, times = [], {}
    for method in METHODS:
        if method == "net" and model is None:
            continue
        times[method] = 0.0
        for split in splits_of(ds):
            frames = frames_of(ds, split)
            if method != "raw":
                args = ["dehaze", "--dataset", str(ds), "--split", split, "--method", method,
                        "--force"]
                if method == "net":
                    args += ["--model", str(model)]
                t0 = time.perf_counter()
                ra6d.run(*args)
                times[method] += time.perf_counter() - t0
            q = ra6d.run("quality", "--dataset", str(ds), "--split", split, "--format", "json",
                         *(["--images", "aerosol"] if method == "raw" else []))
            qrows = {r["object"]: r for r in json.loads(q.stdout)["rows"]}
            per_obj: dict[int, list[tuple[float, float]]] = {}
            for sc, im, obj in frames:
                clean = read_png(sc / "clean" / "rgb" / f"{im:06d}.png")
                sub = "rgb" if method == "raw" else "restored"
                img = read_png(sc / "aerosol" / sub / f"{im:06d}.png")
                if method != "raw":
                    dst = keep / method / split / sc.name / f"{im:06d}.png"
                    dst.parent.mkdir(parents=True, exist_ok=True)
                    shutil.copy(sc / "aerosol" / sub / f"{im:06d}.png", dst)
                per_obj.setdefault(obj, []).append((psnr(img, clean), ssim(img, clean)))
            for obj, v in sorted(per_obj.items()):
                r = qrows.get(names[obj], {})
                records.append({
                    "split": split, "photo": names[obj], "method": method, "frames": len(v),
                    "psnr_db": float(np.mean([a for a, _ in v])),
                    "ssim": float(np.mean([b for _, b in v])),
                    "ra6d_quality_psnr_db": r.get("psnr_db"),
                    "ra6d_quality_ssim": r.get("ssim"),
                })
    return records, times


# ----------------------------------------------------------------------------- report
def mean(v):
    v = list(v)
    return float(np.mean(v)) if v else float("nan")


def md_tables(title: str, recs: list[dict], times: dict, betas: dict | None) -> str:
    methods = [m for m in METHODS if any(r["method"] == m for r in recs)]
    splits = sorted({r["split"] for r in recs}, reverse=True)
    photos = list(dict.fromkeys(r["photo"] for r in recs))
    sel = lambda **kw: [r for r in recs if all(r[k] == v for k, v in kw.items())]  # noqa: E731
    out = [f"### {title}", ""]
    head = "| method | " + " | ".join(f"{s} PSNR / SSIM" for s in splits) + " | all PSNR | all SSIM | dehaze s |"
    out += [head, "|" + "---|" * (len(splits) + 4)]
    for m in methods:
        cells = [f"{mean(r['psnr_db'] for r in sel(method=m, split=s)):.2f} / "
                 f"{mean(r['ssim'] for r in sel(method=m, split=s)):.4f}" for s in splits]
        allr = sel(method=m)
        tm = "-" if m == "raw" else f"{times.get(m, 0):.1f}"
        out.append(f"| {m} | " + " | ".join(cells) +
                   f" | {mean(r['psnr_db'] for r in allr):.2f} | {mean(r['ssim'] for r in allr):.4f} | {tm} |")
    out += ["", "| photo | density | " + ("beta 1/m | " if betas else "") +
            " | ".join(f"{m} PSNR / SSIM" for m in methods) + " |",
            "|" + "---|" * (len(methods) + 2 + (1 if betas else 0))]
    for p in photos:
        for s in splits:
            cells = []
            for m in methods:
                r = sel(method=m, split=s, photo=p)
                cells.append(f"{r[0]['psnr_db']:.2f} / {r[0]['ssim']:.4f}" if r else "-")
            b = f"{betas[(p, s)]:.4f} | " if betas else ""
            out.append(f"| {p} | {s} | {b}" + " | ".join(cells) + " |")
    out.append("")
    return "\n".join(out)


def agreement(recs: list[dict]) -> dict:
    dp = [abs(r["psnr_db"] - r["ra6d_quality_psnr_db"]) for r in recs if r["ra6d_quality_psnr_db"] is not None]
    ds = [abs(r["ssim"] - r["ra6d_quality_ssim"]) for r in recs if r["ra6d_quality_ssim"] is not None]
    missing = sum(r["ra6d_quality_psnr_db"] is None for r in recs)
    return {"cells": len(recs), "missing_in_quality": missing,
            "max_abs_diff_psnr_db": max(dp, default=None), "max_abs_diff_ssim": max(ds, default=None)}


# ----------------------------------------------------------------------------- main
def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--ra6d", type=Path, default=REPO / "target" / "release" / "ra6d")
    ap.add_argument("--model", type=Path, default=REPO / "sample_data" / "models" / "dehaze")
    ap.add_argument("--out", type=Path, default=Path("/tmp/ra6d-real-photos"))
    ap.add_argument("--format", choices=("markdown", "json"), default="markdown")
    ap.add_argument("--skip-fog", action="store_true", help="skip the `ra6d fog` part")
    a = ap.parse_args()
    if not a.ra6d.is_file():
        log(f"error: {a.ra6d}: no ra6d binary (run `cargo build --release` or pass --ra6d)")
        return 2
    model = a.model if (a.model / "config.json").is_file() else None
    if model is None:
        log(f"warning: {a.model}: no config.json, --method net is skipped")
    ra6d = Ra6d(a.ra6d)
    a.out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    version = ra6d.run("--version", check=False).stdout.strip()

    photos = load_photos()
    foggy, betas, mean_t = {}, {}, {}
    for p in photos:
        for t in TARGET_T:
            b = solve_beta(p["depth_m"], t)
            betas[(p["name"], split_name(t))] = b
            mean_t[(p["name"], split_name(t))] = float(np.exp(-b * p["depth_m"]).mean())
            foggy[(p["name"], t)] = fog(p["clean"], p["depth_m"], b)
    full, small = a.out / "paired-full", a.out / "paired-net"
    build_paired(full, photos, foggy)
    downscale_dataset(full, small, NET_FACTOR)
    validation = {}
    for ds in (full, small):
        r = ra6d.run("validate", str(ds), check=False)
        validation[ds.name] = {"rc": r.returncode, "stdout": r.stdout.strip()}

    results = {
        "ra6d": str(a.ra6d), "ra6d_version": version, "model": str(model) if model else None,
        "fog": {"A": A_GREY, "target_mean_t": list(TARGET_T), "quantise": "floor(255*I+0.5)"},
        "drawn_depth": {"z_near_m": Z_NEAR, "horizon_y": Y_HORIZON, "z_wall_m": Z_WALL},
        "net_resolution": {"factor": NET_FACTOR, "how": "4x4 box average of the 8-bit PNGs, (sum+8)//16"},
        "photos": [{"name": p["name"], "size_wh": [int(p["clean"].shape[1]), int(p["clean"].shape[0])],
                    "depth": p["depth_kind"], "depth_range_m": p["depth_range_m"], "cam_K": p["cam_K"],
                    "beta_per_m": {split_name(t): betas[(p["name"], split_name(t))] for t in TARGET_T},
                    "mean_t": {split_name(t): mean_t[(p["name"], split_name(t))] for t in TARGET_T}}
                   for p in photos],
        "validate": validation, "resolutions": {}, "fog_command": None,
    }
    md = [f"ra6d: `{version}`, net model: `{model}`", ""]
    for ds, label in ((full, "full"), (small, "net")):
        log(f"scoring {ds} ...")
        recs, times = score_dataset(ra6d, ds, model, a.out / "restored" / ds.name)
        results["resolutions"][label] = {"dataset": str(ds), "records": recs, "dehaze_seconds": times,
                                         "agreement_with_ra6d_quality": agreement(recs)}
        md.append(md_tables(f"{label} resolution ({ds.name})", recs, times, betas))
        ag = agreement(recs)
        md.append(f"Python vs `ra6d quality`: max |dPSNR| = {ag['max_abs_diff_psnr_db']:.2e} dB, "
                  f"max |dSSIM| = {ag['max_abs_diff_ssim']:.2e} over {ag['cells']} cells.\n")

    # -- part 2: plain BOP motorcycle -> `ra6d fog` -> paired
    fog_res: dict = {"status": None}
    if a.skip_fog:
        fog_res["status"] = "skipped (--skip-fog)"
    else:
        h = ra6d.run("fog", "--help", check=False)
        if h.returncode != 0:
            fog_res["status"] = ("skipped: `ra6d fog --help` failed (rc %d): %s"
                                 % (h.returncode, " ".join((h.stderr or h.stdout).strip().splitlines()[:2])))
        else:
            plain, paired = a.out / "plain-motorcycle", a.out / "fog-paired-full"
            build_plain(plain, photos[0])
            v = ra6d.run("validate", str(plain), check=False)
            fog_res["validate_plain"] = {"rc": v.returncode, "stdout": v.stdout.strip()}
            if paired.exists():
                shutil.rmtree(paired)
            cmd = ["fog", "--dataset", str(plain), "--out", str(paired), "--seed", "0"]
            t0 = time.perf_counter()
            r = ra6d.run(*cmd, check=False)
            fog_res["command"] = "ra6d " + " ".join(cmd)
            fog_res["seconds"] = time.perf_counter() - t0
            fog_res["rc"] = r.returncode
            fog_res["stderr"] = r.stderr.strip()[-4000:]
            if r.returncode != 0:
                fog_res["status"] = f"`ra6d fog` failed (rc {r.returncode})"
            else:
                try:
                    fog_res["status"] = "ok"
                    fog_res["splits"] = splits_of(paired)
                    fog_res["frame_meta"] = {  # what `ra6d fog` records per frame
                        str(m.relative_to(paired)): json.loads(m.read_text())
                        for m in sorted(paired.glob("*/*/.ra6d/fog_*.json"))}
                    for k, m in fog_res["frame_meta"].items():
                        md.append(f"`ra6d fog` {k}: mean_tau {m.get('mean_tau', float('nan')):.4f} "
                                  f"(exp(-mean_tau) = {math.exp(-m.get('mean_tau', float('nan'))):.3f}), "
                                  f"level {m.get('level', float('nan')):.4f}, "
                                  f"ground fitted {m.get('ground', {}).get('fitted')}\n")
                    v = ra6d.run("validate", str(paired), check=False)
                    fog_res["validate_paired"] = {"rc": v.returncode, "stdout": v.stdout.strip()}
                    paired_small = a.out / "fog-paired-net"
                    downscale_dataset(paired, paired_small, NET_FACTOR)
                    fog_res["resolutions"] = {}
                    for ds, label in ((paired, "full"), (paired_small, "net")):
                        log(f"scoring {ds} ...")
                        recs, times = score_dataset(ra6d, ds, model, a.out / "restored" / ds.name)
                        fog_res["resolutions"][label] = {
                            "dataset": str(ds), "records": recs, "dehaze_seconds": times,
                            "agreement_with_ra6d_quality": agreement(recs)}
                        md.append(md_tables(f"`ra6d fog` motorcycle, {label} resolution", recs, times, None))
                except Exception as e:  # report and go on: the main tables are done
                    fog_res["status"] = f"failed while scoring: {e}"
    results["fog_command"] = fog_res
    md.append(f"`ra6d fog` part: {fog_res['status']}\n")
    results["problems"] = ra6d.problems
    results["seconds"] = time.perf_counter() - t_start
    md.append(f"Total {results['seconds']:.0f} s.")
    write_json(a.out / "results.json", results)
    log(f"wrote {a.out / 'results.json'}")
    print(json.dumps(results, indent=1) if a.format == "json" else "\n".join(md))
    return 0


if __name__ == "__main__":
    sys.exit(main())
