#!/usr/bin/env python3
"""Side-by-side benchmark of the per-pixel Spearman of `ra6d correlate` against
scipy.stats.spearmanr, on the same arrays.

From a dataset made by `ra6d synth` (default: the test split of the defaults, 400 frames
of 640×480), build the pooled scene-scope arrays of `ra6d correlate --attention target`:
attention = the pair-derived target (float32, computed exactly as ra6d does), error =
|D_aerosol − D_clean| in mm over pixels with a valid clean depth (a missing aerosol
reading counts as the clean depth). Write them as raw files (att.f32, err.u16) for the
Rust side (`RA6D_SPEARMAN_ARRAYS=DIR cargo bench --bench spearman`), then time
scipy.stats.spearmanr on them and report its peak memory.

    python3 benches/spearman_vs_scipy.py --dataset /tmp/b --out /tmp/spearman_arrays
"""
import argparse
import glob
import json
import os
import resource
import statistics
import time

import numpy as np
from PIL import Image
from scipy import stats


def luminance(rgb):
    rgb = rgb.astype(np.float32)
    return np.float32(0.299) * rgb[..., 0] + np.float32(0.587) * rgb[..., 1] + np.float32(0.114) * rgb[..., 2]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--dataset", default="/tmp/b")
    ap.add_argument("--split", default="test")
    ap.add_argument("--out", default="/tmp/spearman_arrays")
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    atts, errs = [], []
    for scene in sorted(glob.glob(f"{a.dataset}/{a.split}/[0-9]*")):
        for p in sorted(glob.glob(f"{scene}/clean/depth/*.png")):
            im = os.path.basename(p)
            dc = np.array(Image.open(p)).astype(np.int32)
            da = np.array(Image.open(f"{scene}/aerosol/depth/{im}")).astype(np.int32)
            yc = luminance(np.array(Image.open(f"{scene}/clean/rgb/{im}").convert("RGB")))
            ya = luminance(np.array(Image.open(f"{scene}/aerosol/rgb/{im}").convert("RGB")))
            d = ya - yc
            lo, hi = d.min(), d.max()
            att = (d - lo) / (hi - lo) if hi > lo else np.zeros_like(d)
            valid = dc > 0
            err = np.where(da > 0, np.abs(da - dc), dc)
            atts.append(att[valid].astype(np.float32))
            errs.append(err[valid].astype(np.uint16))
    att = np.concatenate(atts)
    err = np.concatenate(errs)
    del atts, errs
    os.makedirs(a.out, exist_ok=True)
    att.tofile(f"{a.out}/att.f32")
    err.tofile(f"{a.out}/err.u16")
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    times, rho = [], None
    for _ in range(a.repeats):
        t0 = time.perf_counter()
        rho = stats.spearmanr(att, err).statistic
        times.append(time.perf_counter() - t0)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    print(json.dumps({
        "pixels": int(att.size), "scipy_s": times, "scipy_median_s": statistics.median(times),
        "spearman": float(rho), "peak_rss_mib": peak / 1024, "rss_before_mib": before / 1024,
        "arrays_mib": (att.nbytes + err.nbytes) / 2**20,
    }, indent=1))


if __name__ == "__main__":
    main()
