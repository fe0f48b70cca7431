#!/usr/bin/env python3
"""Side-by-side benchmark of the per-pixel Spearman of `ra6d correlate` against
scipy.stats.spearmanr, on the same arrays, in one run.

From a dataset made by `ra6d synth` (default: the test split of the defaults, 400 frames
of 640×480), build the pooled scene-scope arrays of `ra6d correlate --attention target`:
attention = the pair-derived target (float32, computed exactly as ra6d does), error =
|D_aerosol − D_clean| in mm over pixels with a valid clean depth (a missing aerosol
reading counts as the clean depth). Write them as raw files (att.f32, err.u16), time
scipy.stats.spearmanr on them (one thread, peak memory), then ra6d's statistic on the same
files (`bench_kernels spearman`: packing + counting/radix ranks + one scan, one thread;
the criterion bench `RA6D_SPEARMAN_ARRAYS=DIR cargo bench --bench spearman` times the same
core), and the whole `ra6d correlate --attention target` command on all cores and on one.
Installs its own numpy/scipy/Pillow (setup.sh). Needs `cargo build --release --example
bench_kernels`.

    python3 benches/reference/spearman_vs_scipy.py --dataset /tmp/b --out /tmp/spearman_arrays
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
import glob  # noqa: E402
import json  # noqa: E402
import resource  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
from PIL import Image  # noqa: E402
from scipy import stats  # noqa: E402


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
        rho = float(stats.spearmanr(att, err).statistic)
        times.append(time.perf_counter() - t0)
        C.log(f"scipy.stats.spearmanr: {times[-1]:.1f} s, rho = {rho!r}")
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    n = int(att.size)
    del att, err
    _, out = C.run([C.kernels_bin(), "spearman", a.out, str(a.repeats)], threads=1)
    ours = json.loads(out)
    ours_s = [m / 1000 for m in ours["ms"]]
    C.log(f"ra6d statistic: {ours_s}, rho = {ours['spearman']!r}")
    cmd = [C.ra6d_bin(), "-q", "correlate", "--dataset", a.dataset, "--split", a.split,
           "--attention", "target", "--format", "json"]
    whole = {}
    for th in (C.CORES, "1"):
        whole[th] = []
        for _ in range(a.repeats):
            whole[th].append(C.run(cmd, threads=th)[0])
            if whole[th][-1] > 60:
                break
        C.log(f"ra6d correlate ({th} threads): {whole[th]}")
    s_med, r_med = C.med(times), C.med(ours_s)
    print(json.dumps({
        "pixels": n, "scipy_s": times, "scipy_median_s": s_med, "spearman": rho,
        "peak_rss_mib": peak / 1024, "rss_before_mib": before / 1024,
        "ra6d_statistic_s": ours_s, "ra6d_spearman": ours["spearman"], "ra6d_correlate_s": whole,
        "ratio": s_med / r_med,
    }, indent=1))
    w2, w1 = C.med(whole[C.CORES]), C.med(whole["1"])
    C.emit({
        "what": f"`correlate`: per-pixel Spearman, {n:,} pixels ({a.split} split of {a.dataset})",
        "ra6d": f"{C.fmt_s(r_med)} (statistic, 1 thread; {C.runs(ours_s)}); whole command with "
                f"decoding, 10 rows and the bootstrap {C.fmt_s(w2)} ({C.CORES} threads), "
                f"{C.fmt_s(w1)} (1 thread)",
        "reference": f"`scipy.stats.spearmanr`, 1 thread: {C.fmt_s(s_med)} ({C.runs(times)}); "
                     f"peak {peak / 2**20:.1f} GiB",
        "ratio": f"**{s_med / r_med:.1f}×** (statistic, 1 thread each); {s_med / w2:.1f}× for "
                 f"the whole command; ρ {ours['spearman']:.10f} vs {rho:.10f}",
        "goal": "≥ 10×",
        "met": "yes" if s_med / r_med >= 10 else "no",
        "command": f"`python3 benches/reference/spearman_vs_scipy.py --dataset {a.dataset} --out {a.out}`",
    })


if __name__ == "__main__":
    main()
