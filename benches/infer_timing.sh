#!/usr/bin/env bash
# Per-stage milliseconds of `ra6d infer` at 640×480 (docs/benchmarks.md).
#
#   benches/infer_timing.sh DATASET MODEL_DIR [RUNS]
#   OBJECTS=cat benches/infer_timing.sh …     # only the frames of these objects
#
# Runs `ra6d infer` RUNS times (default 3) on the test split with one frame at a time
# (latency; the network still uses both cores through rayon) and once with two frames at
# a time (throughput), and prints the per-stage means of each run and their medians.
set -euo pipefail
ds=${1:?dataset}; model=${2:?model dir}; runs=${3:-3}
bin=${RA6D:-target/release/ra6d}
sel=(); if [ -n "${OBJECTS:-}" ]; then sel=(--objects "$OBJECTS"); fi
tmp=$(mktemp -d); trap 'rm -rf "$tmp"' EXIT
for i in $(seq 1 "$runs"); do
  "$bin" -q infer --dataset "$ds" --model "$model" --jobs 1 "${sel[@]}" --out "$tmp/run$i.csv" >/dev/null
done
"$bin" -q infer --dataset "$ds" --model "$model" --jobs 2 "${sel[@]}" --out "$tmp/par.csv" >/dev/null
python3 - "$tmp" "$runs" <<'PY'
import json, statistics, sys
tmp, runs = sys.argv[1], int(sys.argv[2])
stages = ["read", "dehaze", "agp", "network", "voting", "fit", "total"]
rows = [json.load(open(f"{tmp}/run{i}.csv.json")) for i in range(1, runs + 1)]
print("| run | " + " | ".join(stages) + " | frames/s |")
print("|---|" + "---:|" * (len(stages) + 1))
for i, r in enumerate(rows, 1):
    t = r["timing_ms"]
    print(f"| {i} (1 frame at a time) | " + " | ".join(f"{t[s]:.1f}" for s in stages) + f" | {r['frames_per_s']:.2f} |")
med = {s: statistics.median(r["timing_ms"][s] for r in rows) for s in stages}
print("| **median** | " + " | ".join(f"**{med[s]:.1f}**" for s in stages) + f" | {statistics.median(r['frames_per_s'] for r in rows):.2f} |")
p = json.load(open(f"{tmp}/par.csv.json"))
t = p["timing_ms"]
print(f"| 2 frames at a time | " + " | ".join(f"{t[s]:.1f}" for s in stages) + f" | {p['frames_per_s']:.2f} |")
print(f"\n{rows[0]['frames']} frames; model {rows[0]['model']} ({rows[0]['method']})")
PY
