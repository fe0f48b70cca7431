#!/usr/bin/env bash
# Every fuzz target for SECONDS_EACH seconds (default 600) each, two at a time, from the seeded corpus
# (docs/reliability.md, "Fuzzing"). Needs the nightly toolchain and cargo-fuzz
# (`cargo install cargo-fuzz`). Findings land in fuzz/artifacts/<target>/, logs in
# fuzz/logs/<target>.log (libFuzzer's final stats at the end of each).
#
#   bash fuzz/run_all.sh            # ~10 min to build (an hour on 2 busy cores), 30 min to run
#   SECONDS_EACH=60 bash fuzz/run_all.sh
set -euo pipefail
cd "$(dirname "$0")"
each=${SECONDS_EACH:-600}
python3 seed.py
# no sanitizer (ra6d's readers are safe Rust: a panic, an abort, a hang or running out of
# memory is what there is to find), debug assertions on (integer overflow panics)
cargo +nightly fuzz build -s none -a
bin=target/x86_64-unknown-linux-gnu/release
mkdir -p logs
run() {
  mkdir -p "artifacts/$1"
  local rc=0
  "$bin/$1" "corpus/$1" -artifact_prefix="artifacts/$1/" -max_total_time="$each" \
    -rss_limit_mb=2048 -timeout=10 -print_final_stats=1 > "logs/$1.log" 2>&1 || rc=$?
  echo "$1: exit $rc, $(grep -E '^stat::number_of_executed_units' "logs/$1.log" | awk '{print $2}') runs," \
    "$(grep -oE 'cov: [0-9]+' "logs/$1.log" | tail -1), findings: $(ls "artifacts/$1" | wc -l)"
}
(run ply; run dataset_json; run exr) &
(run results_csv; run png_depth; run plan) &
wait
