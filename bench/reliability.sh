#!/usr/bin/env bash
# The reliability suite's long runs: the CI-sized tests of tests/reliability/ with larger counts,
# each bounded in time, loopback only. Prints each test's summary line ("reliability ...") and
# writes them to OUT/reliability.txt for docs/reliability.md.
#
#   bench/reliability.sh [--build DIR] [--out DIR] [--kills N] [--requests N] [--seed S] [--minutes M]
#
# Defaults: 200 kill -9 of skyprobed while it captures and clients download, 100000 grammar-based
# attack requests, seed 1, at most 60 minutes per test.
set -euo pipefail

build=build
out=out/reliability
kills=200
requests=100000
seed=1
minutes=60
while [ $# -gt 0 ]; do
  case "$1" in
    --build) build="$2"; shift 2 ;;
    --out) out="$2"; shift 2 ;;
    --kills) kills="$2"; shift 2 ;;
    --requests) requests="$2"; shift 2 ;;
    --seed) seed="$2"; shift 2 ;;
    --minutes) minutes="$2"; shift 2 ;;
    *) echo "bench/reliability.sh: unknown option $1" >&2; exit 64 ;;
  esac
done

cmake --build "$build" --target test_reliability
mkdir -p "$out"
summary="$out/reliability.txt"
: > "$summary"
run() {
  local filter="$1"
  local log="$out/${filter//[^A-Za-z]/_}.log"
  echo "== $filter" >&2
  if ! SKYPROBE_RELIABILITY_KILLS="$kills" SKYPROBE_RELIABILITY_REQUESTS="$requests" \
      SKYPROBE_RELIABILITY_SEED="$seed" timeout "$((minutes * 60))" \
      "$build/tests/test_reliability" --gtest_filter="$filter" > "$log" 2>&1; then
    echo "FAILED: $filter (see $log)" | tee -a "$summary"
  fi
  grep '^reliability ' "$log" | tee -a "$summary" || true
}
run 'Reliability.RandomKills*'
run 'Reliability.GrammarBasedHttpAttack*'
run 'Reliability.IoFaults*'
echo "summary: $summary" >&2
