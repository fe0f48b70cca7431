#!/usr/bin/env python3
"""A copy of a paired split whose aerosol depth is rewritten per pixel from the clean twin
(everything else symbolic links to the original), to measure what each part of the
aerosol depth costs a model (docs/results.md, "Session 30").

    python3 benches/depth_variant.py SRC DST MODE
    MODE: holes_clean  (holes filled from the clean depth, readings kept)
          noise_clean  (readings replaced by the clean ones, holes kept)
          clean        (the clean depth)
"""

import os
import sys

import numpy as np
from PIL import Image

MODES = {
    "holes_clean": lambda a, c: np.where(a > 0, a, c),
    "noise_clean": lambda a, c: np.where(a > 0, c, 0),
    "clean": lambda a, c: c,
}


def main() -> int:
    src, dst, mode = sys.argv[1:4]
    if mode not in MODES:
        print(f"MODE: one of {', '.join(MODES)}", file=sys.stderr)
        return 2
    rewrite = MODES[mode]
    for root, _, files in os.walk(src):
        rel = os.path.relpath(root, src)
        out = os.path.join(dst, rel)
        os.makedirs(out, exist_ok=True)
        parts = rel.split(os.sep)
        aerosol_depth = len(parts) >= 2 and parts[-2:] == ["aerosol", "depth"]
        for f in files:
            s, d = os.path.join(root, f), os.path.join(out, f)
            if aerosol_depth and f.endswith(".png"):
                a = np.array(Image.open(s))
                c = np.array(Image.open(os.path.join(root, "..", "..", "clean", "depth", f)))
                Image.fromarray(rewrite(a, c).astype(a.dtype)).save(d)
            else:
                os.symlink(os.path.abspath(s), d)
    return 0


if __name__ == "__main__":
    sys.exit(main())
