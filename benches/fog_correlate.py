#!/usr/bin/env python3
"""Does attention still predict depth error on `ra6d fog` output of a real RGB-D capture?

The real capture: the Middlebury 2014 "Motorcycle" left view with its ground-truth depth
(scikit-image's `data.stereo_motorcycle()`, calibration as in benches/real_photos.py),
written as a plain BOP dataset of N frames (the same capture; each frame gets its own
steam from `ra6d fog`, seeded by its id), with one stand-in ground-truth instance on the
optical axis at the median depth of the image centre (the motorcycle), where the plumes
gather. Then `ra6d fog`, `ra6d dehaze` with each method, and
`ra6d correlate` (per-pixel and binned Spearman between attention and |D_aerosol − D_clean|).

    pip install scikit-image
    python3 benches/fog_correlate.py --model sample_data/models/dehaze [--frames 12]
"""

import argparse
import json
import shutil
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
import real_photos as rp  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ra6d", default="target/release/ra6d")
    ap.add_argument("--model", default="sample_data/models/dehaze")
    ap.add_argument("--out", default="/tmp/ra6d-fog-correlate")
    ap.add_argument("--frames", type=int, default=12)
    ap.add_argument("--density", type=float, default=1.0)
    a = ap.parse_args()
    out = Path(a.out)
    if out.exists():
        shutil.rmtree(out)
    moto = rp.load_photos()[0]
    plain = out / "plain"
    rp.write_models(plain, ["motorcycle"])
    sc = plain / "test" / "000001"
    rp.write_json(sc / "scene_camera.json",
                  {str(i): {"cam_K": moto["cam_K"], "depth_scale": 1.0} for i in range(a.frames)})
    import numpy as np

    d = moto["depth_png"]
    h, w = d.shape
    centre = d[h // 4: 3 * h // 4, w // 4: 3 * w // 4]
    z = float(np.median(centre[centre > 0]))
    gt = {"cam_R_m2c": [1, 0, 0, 0, 1, 0, 0, 0, 1], "cam_t_m2c": [0.0, 0.0, z], "obj_id": 1}
    rp.write_json(sc / "scene_gt.json", {str(i): [gt] for i in range(a.frames)})
    for i in range(a.frames):
        rp.write_png(sc / "rgb" / f"{i:06d}.png", moto["clean"])
        rp.write_png(sc / "depth" / f"{i:06d}.png", moto["depth_png"])
    fogged = out / "fogged"

    def run(*args):
        r = subprocess.run([a.ra6d, *args], capture_output=True, text=True)
        if r.returncode != 0:
            sys.exit(f"ra6d {' '.join(args)} failed:\n{r.stderr}")
        return r.stdout

    run("fog", "--dataset", str(plain), "--out", str(fogged), "--density", str(a.density), "-q")
    rows = []
    for method in ("target", "dcp", "cap", "net"):
        extra = ["--model", a.model] if method == "net" else []
        run("dehaze", "--dataset", str(fogged), "--method", method, "--force", "-q", *extra)
        c = json.loads(run("correlate", "--dataset", str(fogged), "--format", "json"))
        rows.append((method, c))
    taus = [json.loads(p.read_text())["mean_tau"]
            for p in sorted((fogged / "test/000001/.ra6d").glob("fog_*.json"))]
    print(f"{a.frames} frames of the real Motorcycle capture through `ra6d fog` "
          f"(density {a.density}; mean τ per frame {min(taus):.2f}–{max(taus):.2f})\n")
    print("| attention | per-pixel ρ | 95 % CI | binned ρ |")
    print("|---|---:|---|---:|")
    for method, c in rows:
        r = next(r for r in c["rows"] if r["scope"] == "scene" and r["object"] == "all")
        lo, hi = r["ci95"]
        print(f"| {method} | {r['spearman']:.3f} | [{lo:.3f}, {hi:.3f}] | "
              f"{r['spearman_binned']:.3f} |")
    (out / "correlate.json").write_text(json.dumps({m: c for m, c in rows}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
