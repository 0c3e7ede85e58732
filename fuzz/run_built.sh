#!/usr/bin/env bash
# Runs already built fuzz binaries (cargo +nightly fuzz build) for SECONDS each, with the
# budgets of run.sh, without rebuilding them first.
set -euo pipefail
cd "$(dirname "$0")"
seconds=${SECONDS_PER_TARGET:-600}
bin=target/x86_64-unknown-linux-gnu/release
mkdir -p logs
for t in "$@"; do
  mkdir -p "corpus/$t" "artifacts/$t"
  "$bin/$t" "corpus/$t" -max_total_time="$seconds" -timeout="${TIMEOUT:-1}" -rss_limit_mb=1024 -malloc_limit_mb=1024 -max_len=1048576 \
    -artifact_prefix="artifacts/$t/" -print_final_stats=1 > "logs/$t.log" 2>&1 || echo "$t stopped with a finding: see logs/$t.log and artifacts/$t/"
  echo "$t: $(grep -E 'stat::number_of_executed_units' "logs/$t.log" | tail -1)"
done
