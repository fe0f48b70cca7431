#!/usr/bin/env python3
"""`ra6d agp` against the time to decode its inputs alone, in one run.

On a split that `ra6d dehaze` has run on (restored RGB + attention EXR per aerosol
frame; this script runs `ra6d dehaze --method dcp` first when they are missing — the
files agp reads are the same whatever the method), alternately times
  * `ra6d agp --force` (12,800 points: the AGP and the clean cloud of every frame, PLY
    written), and
  * `bench_kernels decode`: decoding the same five files per frame (aerosol depth,
    restored RGB, attention EXR, clean depth, clean RGB) with ra6d's readers, frames in
    parallel as agp runs them, nothing else;
--repeats times each on all cores, then on one thread (RAYON_NUM_THREADS=1).

    python3 benches/reference/agp_vs_decode.py --dataset /tmp/b
"""
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _common as C  # noqa: E402

import argparse  # noqa: E402
import glob  # noqa: E402
import json  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--dataset", default="/tmp/b")
    ap.add_argument("--split", default="test")
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    ra6d = C.ra6d_bin()
    scenes = sorted(glob.glob(f"{a.dataset}/{a.split}/[0-9]*"))
    if not all(os.path.isdir(f"{s}/aerosol/restored") and os.path.isdir(f"{s}/aerosol/attention") for s in scenes):
        C.log("no restored RGB / attention yet: ra6d dehaze --method dcp")
        C.run([ra6d, "-q", "dehaze", "--dataset", a.dataset, "--split", a.split, "--method", "dcp"])
    agp = [ra6d, "-q", "agp", "--dataset", a.dataset, "--split", a.split, "--force"]
    dec = [C.kernels_bin(), "decode", a.dataset, a.split, "1"]
    t = {}
    frames = None
    for th in (C.CORES, "1"):
        t[th] = {"agp": [], "decode": []}
        for _ in range(a.repeats):
            t[th]["agp"].append(C.run(agp, threads=th)[0])
            dt, out = C.run(dec, threads=th)
            frames = json.loads(out)["frames"]
            t[th]["decode"].append(json.loads(out)["ms"][0] / 1000)
        C.log(f"{th} threads: {t[th]}")
    print(json.dumps({"frames": frames, "s": t}, indent=1))
    m = {th: (C.med(v["agp"]), C.med(v["decode"])) for th, v in t.items()}
    C.emit({
        "what": f"`agp`: {frames} frames of 640×480, 12,800 points, AGP + clean cloud, PLY written",
        "ra6d": f"{C.fmt_s(m[C.CORES][0])} ({C.runs(t[C.CORES]['agp'])}) = {frames / m[C.CORES][0]:.0f} frames/s "
                f"({C.CORES} threads); {C.fmt_s(m['1'][0])} (1 thread)",
        "reference": f"decoding the same inputs only: {C.fmt_s(m[C.CORES][1])} ({C.runs(t[C.CORES]['decode'])}; "
                     f"{C.CORES} threads); {C.fmt_s(m['1'][1])} (1 thread)",
        "ratio": f"**{m[C.CORES][0] / m[C.CORES][1]:.2f}×** the decode time ({C.CORES} threads), "
                 f"{m['1'][0] / m['1'][1]:.2f}× (1 thread)",
        "goal": "≤ 1.5×",
        "met": "yes" if m[C.CORES][0] / m[C.CORES][1] <= 1.5 else "no",
        "command": f"`python3 benches/reference/agp_vs_decode.py --dataset {a.dataset}`",
    })


if __name__ == "__main__":
    main()
