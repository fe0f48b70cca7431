#!/usr/bin/env bash
# Every row of docs/benchmarks.md's "Side by side with the references" in one run, then
# the markdown table. Each row's ratio is measured within its own script, ra6d and the
# reference on the same input, back to back (medians of 3 where a run is under a minute).
#
#   cargo build --release --bin ra6d --example bench_kernels
#   bash benches/reference/run_all.sh                # ~25 min on 2 cores; data in /tmp/ra6d-ref
#   SMALL=1 bash benches/reference/run_all.sh        # a few minutes, small inputs (checks the scripts)
#
# Environment: RA6D (default target/release/ra6d), RA6D_KERNELS (default
# target/release/examples/bench_kernels), RA6D_REF_DATA (default /tmp/ra6d-ref),
# RA6D_REF_VENV (the reference's venv, default /tmp/ra6d-ref-venv; setup.sh makes it).
# Rows and logs go to $RA6D_REF_DATA/rows.jsonl and $RA6D_REF_DATA/*.log.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
root=$(cd "$here/../.." && pwd)
cd "$root"
data=${RA6D_REF_DATA:-/tmp/ra6d-ref${SMALL:+-small}}
mkdir -p "$data"
: > "$data/rows.jsonl"
py=$(bash "$here/setup.sh")
export RA6D=${RA6D:-$root/target/release/ra6d} RA6D_KERNELS=${RA6D_KERNELS:-$root/target/release/examples/bench_kernels}
for b in "$RA6D" "$RA6D_KERNELS"; do
  [ -x "$b" ] || { echo "run_all.sh: $b missing: cargo build --release --bin ra6d --example bench_kernels" >&2; exit 2; }
done

machine() {
  echo "$(date -u '+%Y-%m-%d %H:%M UTC'), $(nproc) cores, load $(cut -d' ' -f1-3 /proc/loadavg);" \
    "busiest other processes: $(ps -eo pcpu=,comm= --sort=-pcpu | awk '$1 > 5 {printf "%s (%s %%) ", $2, $1}')"
}
echo "start: $(machine)" | tee "$data/machine.txt" >&2

if [ -n "${SMALL:-}" ]; then
  synth_args=(--frames 3) eval_args=(--estimates 1000) norm_args=(--frames 2) ref_args=(--frames 2)
else
  synth_args=() eval_args=() norm_args=() ref_args=()
fi
row() {  # name, command…
  local name=$1; shift
  echo "== $name: $*" >&2
  "$@" 2> >(tee "$data/$name.log" >&2) | tee -a "$data/$name.out" | sed -n 's/^ROW //p' >> "$data/rows.jsonl"
}
rm -f "$data"/*.out
row synth "$py" "$here/synth_default.py" --out "$data/b" "${synth_args[@]}"
row eval "$py" "$here/eval_vs_numpy.py" "${eval_args[@]}"
row correlate "$py" "$here/spearman_vs_scipy.py" --dataset "$data/b" --out "$data/spearman_arrays"
row normals "$py" "$here/normals_vs_open3d.py" --dataset "$data/b" "${norm_args[@]}"
row refine "$py" "$here/refine_vs_open3d.py" --data "$data/refine" "${ref_args[@]}"
row agp "$py" "$here/agp_vs_decode.py" --dataset "$data/b"
row infer "$py" "$here/infer_speed.py" --dataset "$data/b"
echo "end: $(machine)" | tee -a "$data/machine.txt" >&2

"$py" - "$data/rows.jsonl" "$data/machine.txt" <<'PY'
import json, sys
rows = [json.loads(l) for l in open(sys.argv[1]) if l.strip()]
for l in open(sys.argv[2]):
    print(f"<!-- {l.strip()} -->")
print("| what | ra6d | reference | ratio | goal | met? | command |")
print("|---|---|---|---|---|---|---|")
for r in rows:
    print("| " + " | ".join(r[k].replace("|", "\\|") for k in
                            ("what", "ra6d", "reference", "ratio", "goal", "met", "command")) + " |")
PY
