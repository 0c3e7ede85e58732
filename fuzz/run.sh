#!/usr/bin/env bash
# Runs every fuzz target (or those named) for SECONDS each, one after the other, with the
# budgets of README.md; prints each target's executions and any crash. Needs the nightly
# toolchain and cargo-fuzz (`cargo install cargo-fuzz`).
set -euo pipefail
cd "$(dirname "$0")"
seconds=${SECONDS_PER_TARGET:-600}
# The hang limit per input, in seconds of wall time of the instrumented build (ASan, debug
# assertions): 1 on an idle machine; on a loaded one such a build is 10-100x slower than the
# release build, so raise it and time what it reports in release (RUNS.md).
hang=${HANG_SECONDS:-1}
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(checkpoint image npy yaml_config predictions coco mesh multipart)
mkdir -p logs
for t in "${targets[@]}"; do
  mkdir -p "corpus/$t" "artifacts/$t"
  echo "== $t: ${seconds}s"
  # -timeout: an input taking longer is a hang; -rss_limit_mb / -malloc_limit_mb: 1 GiB for
  # inputs of at most 1 MiB.
  cargo +nightly fuzz run "$t" "corpus/$t" -- \
    -max_total_time="$seconds" -timeout="$hang" -rss_limit_mb=1024 -malloc_limit_mb=1024 -max_len=1048576 \
    -artifact_prefix="artifacts/$t/" -print_final_stats=1 > "logs/$t.log" 2>&1 || echo "   $t stopped with a finding: see logs/$t.log and artifacts/$t/"
  grep -E "stat::number_of_executed_units|Done [0-9]+ runs" "logs/$t.log" | tail -1 || true
done
