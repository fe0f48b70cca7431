#!/usr/bin/env python3
"""`ra6d refine` on a fresh synthetic test split: accuracy before and after, per variant.

Starts every ground-truth instance (visib_fract >= 0.1) off by a rotation of 8-15 deg
about a random axis and a translation of 15-30 mm in a random direction (seeded), then
refines against the clean and the aerosol depth with each kernel, with and without the
reliability weighting (1 - attention of `ra6d dehaze --method net`), and scores every
CSV with `ra6d eval`. See benches/refine.md.
"""
import argparse
import json
import math
import os
import random
import subprocess
import sys
import time


def run(cmd, **kw):
    r = subprocess.run(cmd, capture_output=True, text=True, **kw)
    if r.returncode != 0:
        sys.exit(f"failed: {' '.join(cmd)}\n{r.stderr}")
    return r


def rot(axis, ang):
    x, y, z = axis
    c, s = math.cos(ang), math.sin(ang)
    C = 1 - c
    return [
        [c + x * x * C, x * y * C - z * s, x * z * C + y * s],
        [y * x * C + z * s, c + y * y * C, y * z * C - x * s],
        [z * x * C - y * s, z * y * C + x * s, c + z * z * C],
    ]


def unit(rng):
    while True:
        v = [rng.gauss(0, 1) for _ in range(3)]
        n = math.sqrt(sum(a * a for a in v))
        if n > 1e-6:
            return [a / n for a in v]


def perturbed(ds, split, seed, out):
    rng = random.Random(seed)
    rows = ["scene_id,im_id,obj_id,score,R,t,time"]
    sroot = os.path.join(ds, split)
    for scene in sorted(os.listdir(sroot)):
        gt = json.load(open(os.path.join(sroot, scene, "scene_gt.json")))
        info = json.load(open(os.path.join(sroot, scene, "scene_gt_info.json")))
        for im in sorted(gt, key=int):
            for g, i in zip(gt[im], info[im]):
                if i.get("visib_fract", 1.0) < 0.1:
                    continue
                R = [g["cam_R_m2c"][0:3], g["cam_R_m2c"][3:6], g["cam_R_m2c"][6:9]]
                dR = rot(unit(rng), math.radians(rng.uniform(8, 15)))
                Rn = [[sum(dR[a][k] * R[k][b] for k in range(3)) for b in range(3)] for a in range(3)]
                d = unit(rng)
                m = rng.uniform(15, 30)
                t = [g["cam_t_m2c"][k] + m * d[k] for k in range(3)]
                rows.append(
                    f"{int(scene)},{im},{g['obj_id']},1.0,"
                    + " ".join(f"{v:.9f}" for r in Rn for v in r)
                    + ","
                    + " ".join(f"{v:.6f}" for v in t)
                    + ",0.0"
                )
    with open(out, "w") as f:
        f.write("\n".join(rows) + "\n")
    return len(rows) - 1


def score(ra6d, ds, csv, cond):
    # no sidecar for the start poses: pass the condition to eval's table label only
    r = run([ra6d, "eval", "--dataset", ds, "--predictions", csv, "--format", "json", "-q"])
    s = json.loads(r.stdout.splitlines()[0])
    return s["mean_accuracy"], {o["name"]: o["accuracy"] for o in s["objects"]}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--ra6d", default="target/release/ra6d")
    ap.add_argument("--data", default="/tmp/ra6d-refine")
    ap.add_argument("--frames", type=int, default=15)
    ap.add_argument("--seed", type=int, default=8086)
    ap.add_argument("--model", default="sample_data/models/dehaze")
    a = ap.parse_args()
    ds = a.data
    if not os.path.isdir(os.path.join(ds, "test")):
        run([a.ra6d, "synth", "--out", ds, "--frames", str(a.frames), "--splits", "test",
             "--seed", str(a.seed), "-q"])
        run([a.ra6d, "dehaze", "--dataset", ds, "--split", "test", "--method", "net",
             "--model", a.model, "-q"])
    start = os.path.join(ds, "start.csv")
    n = perturbed(ds, "test", a.seed + 1, start)
    results = []
    base, _ = score(a.ra6d, ds, start, None)
    results.append({"condition": "-", "variant": "start (no refine)", "accuracy": base, "ms": None})
    for cond in ["clean", "aerosol"]:
        variants = [("tukey", "none"), ("one-sided", "none")]
        if cond == "aerosol":
            variants += [("tukey", "attention"), ("one-sided", "attention")]
        for kernel, weight in variants:
            out = os.path.join(ds, f"refined-{cond}-{kernel}-{weight}.csv")
            t0 = time.time()
            run([a.ra6d, "refine", "--dataset", ds, "--predictions", start, "--condition", cond,
                 "--kernel", kernel, "--weight", weight, "--hypotheses", "0", "--out", out, "-q"])
            wall = time.time() - t0
            side = json.load(open(out + ".json"))["refine"]
            acc, per = score(a.ra6d, ds, out, cond)
            results.append({"condition": cond, "variant": f"{kernel}, weight {weight}",
                            "accuracy": acc, "per_object": per, "ms": side["ms_per_object"],
                            "accepted": side["accepted"], "kept": side["kept"], "wall_s": wall})
    print(f"{n} start poses (8-15 deg, 15-30 mm off), {a.frames} frames per object, seed {a.seed}\n")
    print("| depth | variant | ADD(-S) < 0.1 d | refined / kept | ms per object |")
    print("|---|---|---|---|---|")
    for r in results:
        ms = "-" if r["ms"] is None else f"{r['ms']:.2f}"
        ak = "-" if "accepted" not in r else f"{r['accepted']} / {r['kept']}"
        print(f"| {r['condition']} | {r['variant']} | {100 * r['accuracy']:.1f} % | {ak} | {ms} |")
    json.dump(results, open(os.path.join(ds, "results.json"), "w"), indent=1)


if __name__ == "__main__":
    main()
