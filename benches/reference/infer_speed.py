#!/usr/bin/env python3
"""`ra6d infer` milliseconds per frame and frames per second at 640×480 (the shipped RA6D
student on aerosol frames by default), from the sidecar's per-stage means: --repeats runs
with one frame in flight (`--jobs 1`, latency; the network still uses all cores through
rayon), one with one frame and one thread (RAYON_NUM_THREADS=1), and one with two frames
in flight (`--jobs 2`, throughput). benches/infer_timing.sh prints the per-stage table.

    python3 benches/reference/infer_speed.py --dataset /tmp/b --objects cat
"""
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _common as C  # noqa: E402

import argparse  # noqa: E402
import json  # noqa: E402
import tempfile  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--dataset", default="/tmp/b")
    ap.add_argument("--model", default=os.path.join(C.ROOT, "sample_data/models/ra6d"))
    ap.add_argument("--objects", default="cat")
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    tmp = tempfile.mkdtemp(prefix="ra6d-infer-")
    base = [C.ra6d_bin(), "-q", "infer", "--dataset", a.dataset, "--model", a.model, "--objects", a.objects]

    def one(name, jobs, threads):
        out = os.path.join(tmp, f"{name}.csv")
        C.run(base + ["--jobs", str(jobs), "--out", out], threads=threads)
        s = json.load(open(out + ".json"))
        return s["timing_ms"], s["frames_per_s"], s["frames"], s.get("condition", "?")

    lat = [one(f"lat{i}", 1, C.CORES) for i in range(a.repeats)]
    single = one("single", 1, 1)
    par = one("par", 2, C.CORES)
    for name, r in [("jobs 1", x) for x in lat] + [("1 thread", single), ("jobs 2", par)]:
        C.log(f"{name}: {json.dumps(r[0])} {r[1]:.2f} frames/s")
    total = C.med(x[0]["total"] for x in lat)
    fps = C.med(x[1] for x in lat)
    stages = {k: C.med(x[0][k] for x in lat) for k in lat[0][0]}
    print(json.dumps({"frames": lat[0][2], "jobs1_median_ms": stages, "jobs1_fps": fps,
                      "one_thread": single[0], "jobs2": par[0], "jobs2_fps": par[1]}, indent=1))
    order = ["read", "dehaze", "localise", "agp", "network", "voting", "fit"]
    st = ", ".join(f"{k} {stages[k]:.0f}" for k in order + sorted(set(stages) - set(order) - {"total"})
                   if k in stages and (stages[k] >= 0.5 or k in ("read", "fit")))
    each = ", ".join(f"{x[0]['total']:.0f}" for x in lat)
    C.emit({
        "what": f"`infer`: {os.path.basename(a.model.rstrip('/'))} on {lat[0][2]} {lat[0][3]} frames "
                f"({a.objects}) at 640×480",
        "ra6d": f"**{total:.0f} ms a frame**, {fps:.2f} frames/s (1 frame in flight, {C.CORES} threads; "
                f"{each} ms; {st}); "
                f"{single[0]['total']:.0f} ms on 1 thread; **{par[1]:.2f} frames/s** with 2 frames in flight",
        "reference": "—",
        "ratio": "—",
        "goal": "≤ 150 ms a frame; ≥ 6.5 frames/s (below)",
        "met": f"{'yes' if total <= 150 else 'no'}; {'yes' if par[1] >= 6.5 else 'no'}",
        "command": f"`python3 benches/reference/infer_speed.py --dataset {a.dataset} --objects {a.objects}`",
    })


if __name__ == "__main__":
    main()
