#!/usr/bin/env python3
"""`ra6d synth` for the default benchmark (4 objects × 2 splits × 100 frames = 800
clean/aerosol pairs at 640×480) on all cores, once (it takes minutes), with
`/usr/bin/time -v`'s CPU and peak memory, then `ra6d validate`. --binary2 times a second
binary in the same run (e.g. before/after a change) into OUT.2, and checks that the two
datasets decode to the same pixels.

    python3 benches/reference/synth_default.py --out /tmp/b
"""
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _common as C  # noqa: E402

import argparse  # noqa: E402
import re  # noqa: E402
import shutil  # noqa: E402


def synth(binary, out, frames):
    if os.path.exists(out):
        shutil.rmtree(out)
    cmd = ["/usr/bin/time", "-v", binary, "-q", "synth", "--out", out]
    if frames:
        cmd += ["--frames", str(frames)]
    import subprocess
    import time

    t0 = time.perf_counter()
    r = subprocess.run(cmd, env=C.env_threads(C.CORES), capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if r.returncode != 0:
        sys.exit(f"synth failed:\n{r.stderr[-3000:]}")
    user = float(re.search(r"User time \(seconds\): ([\d.]+)", r.stderr).group(1))
    sys_ = float(re.search(r"System time \(seconds\): ([\d.]+)", r.stderr).group(1))
    rss = int(re.search(r"Maximum resident set size \(kbytes\): (\d+)", r.stderr).group(1))
    pairs = sum(len(os.listdir(os.path.join(d, "clean", "rgb")))
                for split in ("train", "test") if os.path.isdir(os.path.join(out, split))
                for d in (os.path.join(out, split, s) for s in os.listdir(os.path.join(out, split)))
                if os.path.isdir(os.path.join(d, "clean", "rgb")))
    C.run([binary, "-q", "validate", out])
    size = sum(os.path.getsize(os.path.join(dp, f)) for dp, _, fs in os.walk(out) for f in fs)
    return {"wall": wall, "user": user, "sys": sys_, "rss_mib": rss / 1024, "pairs": pairs, "bytes": size}


def same_pixels(a, b):
    """Every PNG of a decodes to the same pixels as b's (ra6d inspect's decoder)."""
    from PIL import Image  # only with --binary2 (run under the venv then)
    import numpy as np

    n = 0
    for dp, _, fs in os.walk(a):
        for f in fs:
            if f.endswith(".png"):
                p, q = os.path.join(dp, f), os.path.join(b, os.path.relpath(os.path.join(dp, f), a))
                if not np.array_equal(np.array(Image.open(p)), np.array(Image.open(q))):
                    return f"differs: {p}"
                n += 1
    return f"all {n} PNGs decode to identical pixels"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default="/tmp/b")
    ap.add_argument("--frames", type=int, help="frames per object and split (default: synth's, 100)")
    ap.add_argument("--binary", default=C.ra6d_bin())
    ap.add_argument("--binary2", help="a second ra6d to time in the same run (into OUT.2)")
    a = ap.parse_args()
    if a.binary2:
        import _venv

        _venv.ensure()
    r = synth(a.binary, a.out, a.frames)
    C.log(f"{a.binary}: {r}")
    row = {
        "what": f"`synth` {'defaults' if not a.frames else f'--frames {a.frames}'}: {r['pairs']} clean/aerosol "
                f"pairs at 640×480 + `validate`",
        "ra6d": f"{C.fmt_s(r['wall'])} ({r['wall'] / r['pairs'] * 1000:.0f} ms a pair; CPU {r['user']:.0f} s user + "
                f"{r['sys']:.0f} s sys; peak {r['rss_mib']:.0f} MiB; {r['bytes'] / 1e6:.0f} MB written); validate: exit 0",
        "reference": "—",
        "ratio": "—",
        "goal": "≤ 90 s",
        "met": "yes" if r["wall"] <= 90 else "no",
        "command": f"`python3 benches/reference/synth_default.py --out {a.out}`",
    }
    if a.binary2:
        r2 = synth(a.binary2, a.out + ".2", a.frames)
        C.log(f"{a.binary2}: {r2}")
        row["reference"] = (f"second binary {a.binary2}: {C.fmt_s(r2['wall'])} (CPU {r2['user']:.0f} s user; "
                            f"{r2['bytes'] / 1e6:.0f} MB)")
        row["ratio"] = f"{r['wall'] / r2['wall']:.2f}× ({same_pixels(a.out, a.out + '.2')})"
    C.emit(row)


if __name__ == "__main__":
    main()
