#!/usr/bin/env python3
"""The share of each annotated instance's object pixels (with clean depth) that the
aerosol frame lost, over N random instances of a paired split, overall and per object
(docs/results.md, "Session 30").

    python3 benches/hole_share.py DATASET SPLIT N
"""

import json
import os
import random
import sys

import numpy as np
from PIL import Image


def main() -> int:
    root, split, n = sys.argv[1], sys.argv[2], int(sys.argv[3])
    items = []
    for scene in sorted(os.listdir(f"{root}/{split}")):
        gt = json.load(open(f"{root}/{split}/{scene}/scene_gt.json"))
        for im, entries in gt.items():
            for k, e in enumerate(entries):
                items.append((scene, int(im), k, e["obj_id"]))
    random.seed(0)
    random.shuffle(items)
    shares, per_object = [], {}
    for scene, im, k, obj in items[:n]:
        d = f"{root}/{split}/{scene}"
        mask_path = f"{d}/mask_visib/{im:06d}_{k:06d}.png"
        if not os.path.exists(mask_path):
            continue
        mask = np.array(Image.open(mask_path)) > 0
        aer = np.array(Image.open(f"{d}/aerosol/depth/{im:06d}.png"))
        clean = np.array(Image.open(f"{d}/clean/depth/{im:06d}.png"))
        valid = mask & (clean > 0)
        if valid.sum() < 50:
            continue
        s = ((aer == 0) & valid).sum() / valid.sum()
        shares.append(s)
        per_object.setdefault(obj, []).append(s)
    a = np.array(shares)
    print(
        f"{root} {split}: {len(a)} instances, object depth lost: mean {a.mean():.3f}, "
        f"median {np.median(a):.3f}, > 40 %: {(a > 0.4).mean():.2f}, > 80 %: {(a > 0.8).mean():.2f}"
    )
    for obj, v in sorted(per_object.items()):
        print(f"  obj {obj}: {len(v)} instances, mean {np.mean(v):.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
