#!/usr/bin/env python3
"""Where a pose estimator's rotations go wrong: tilt of the model's z axis, or roll about it.

    python3 benches/rotation_axes.py DATASET PREDICTIONS.csv [--split test]

For every annotated instance of a target with an estimate (the highest score of its
object in its image, as `ra6d eval` takes it) the model-frame error rotation
D = R_gtᵀ R_est is split into a tilt (the angle between the estimated and the true
model z axis) and a roll (the rotation about z left once the tilt is undone). The
built-in cat and globe valve are nearly bodies of revolution about z, so an estimator
that reads their shape but not their texture or small parts gets the tilt and misses
the roll. Prints one line per object: medians and the shares under 15°; with
`--roll-histogram` also the roll's distribution in 30° bins (a near-symmetric object's
half-turn shows as a peak at ±180°). Needs numpy.
"""

import argparse
import csv
import json
import pathlib

import numpy as np


def read_estimates(path):
    best = {}
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            key = (int(r["scene_id"]), int(r["im_id"]), int(r["obj_id"]))
            score = float(r["score"])
            if key in best and best[key][0] >= score:
                continue
            rot = np.array([float(x) for x in r["R"].split()]).reshape(3, 3)
            best[key] = (score, rot)
    return {k: v[1] for k, v in best.items()}


def tilt_and_roll(d):
    """Degrees: the tilt of z under d, and the roll about z once the tilt is undone."""
    z = d[:, 2]
    tilt = np.degrees(np.arccos(np.clip(z[2], -1.0, 1.0)))
    v = np.cross([0.0, 0.0, 1.0], z)
    s = np.linalg.norm(v)
    if s < 1e-12:
        undo = np.eye(3) if z[2] > 0 else np.diag([1.0, -1.0, -1.0])
    else:
        vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
        undo = np.eye(3) + vx + vx @ vx * ((1 - z[2]) / s**2)
    r = undo.T @ d
    return tilt, np.degrees(np.arctan2(r[1, 0], r[0, 0]))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("dataset", type=pathlib.Path)
    ap.add_argument("predictions", type=pathlib.Path)
    ap.add_argument("--split", default="test")
    ap.add_argument("--roll-histogram", action="store_true")
    a = ap.parse_args()
    info = json.loads((a.dataset / "models" / "models_info.json").read_text())
    est = read_estimates(a.predictions)
    per = {}
    for scene in sorted((a.dataset / a.split).iterdir()):
        gt = json.loads((scene / "scene_gt.json").read_text())
        for im, insts in gt.items():
            for g in insts:
                key = (int(scene.name), int(im), g["obj_id"])
                if key not in est:
                    continue
                r_gt = np.array(g["cam_R_m2c"]).reshape(3, 3)
                d = r_gt.T @ est[key]
                total = np.degrees(np.arccos(np.clip((np.trace(d) - 1) / 2, -1.0, 1.0)))
                tilt, roll = tilt_and_roll(d)
                per.setdefault(g["obj_id"], []).append((total, tilt, roll))
    print("object      n  median error  median tilt  median roll  tilt<15°  |roll|<15°")
    for oid in sorted(per):
        e = np.array(per[oid])
        total, tilt, roll = e[:, 0], e[:, 1], np.abs(e[:, 2])
        name = info[str(oid)].get("name", str(oid))
        print(
            f"{name:<10} {len(e):>3} {np.median(total):>12.1f}° {np.median(tilt):>11.1f}° "
            f"{np.median(roll):>11.1f}° {100 * np.mean(tilt < 15):>8.0f}% {100 * np.mean(roll < 15):>10.0f}%"
        )
        if a.roll_histogram:
            h, _ = np.histogram(e[:, 2], bins=np.arange(-180, 181, 30))
            print("  roll in 30° bins from −180°:", " ".join(str(x) for x in h))


if __name__ == "__main__":
    main()
