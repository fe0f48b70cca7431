#!/usr/bin/env python3
"""Accuracy of two methods by the share of each target's object pixels (with clean
depth) that the aerosol frame lost (docs/results.md, "Session 31").

    ra6d eval --dataset D --predictions A.csv --errors A.err.csv   # and B
    python3 benches/gap_by_holes.py D A.err.csv B.err.csv [SPLIT]
"""

import csv
import sys

import numpy as np
from PIL import Image


def lost(root, split, scene, im, k):
    d = f"{root}/{split}/{int(scene):06d}"
    m = np.array(Image.open(f"{d}/mask_visib/{int(im):06d}_{int(k):06d}.png")) > 0
    c = np.array(Image.open(f"{d}/clean/depth/{int(im):06d}.png"))
    a = np.array(Image.open(f"{d}/aerosol/depth/{int(im):06d}.png"))
    sel = m & (c > 0)
    return float(((a == 0) & sel).sum() / sel.sum()) if sel.any() else None


def main() -> int:
    root, a_path, b_path = sys.argv[1:4]
    split = sys.argv[4] if len(sys.argv) > 4 else "test"
    correct = []
    for path in (a_path, b_path):
        rows = csv.DictReader(open(path))
        correct.append(
            {(r["scene_id"], r["im_id"], r["obj_id"], r["gt_index"]): r["correct"] == "true" for r in rows}
        )
    share = {k: lost(root, split, k[0], k[1], k[3]) for k in correct[0]}
    print("object depth lost | targets | A | B | A − B")
    for lo, hi in [(0, 0.2), (0.2, 0.4), (0.4, 0.6), (0.6, 0.8), (0.8, 1.01)]:
        ks = [k for k, v in share.items() if v is not None and lo <= v < hi and k in correct[1]]
        if not ks:
            continue
        a = 100 * np.mean([correct[0][k] for k in ks])
        b = 100 * np.mean([correct[1][k] for k in ks])
        print(f"{lo:.0%}–{min(hi, 1):.0%} | {len(ks)} | {a:.1f} % | {b:.1f} % | {a - b:+.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
