#!/usr/bin/env bash
# Runs every fuzz target of a SKYPROBE_FUZZ build for a bounded time, each on its seed corpus
# (written by fuzz_make_seeds, plus the system's zone files and the example config) and on what
# earlier runs of the same OUT directory found. Stops at the first target that finds a crash,
# a leak, a hang or a failed check, leaving the input that did it in OUT/artifacts/.
#
#   tests/fuzz/run.sh [--build DIR] [--out DIR] [--seconds N]
#
# Defaults: build-fuzz, out/fuzz, 30 s per target.
set -euo pipefail

here=$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)
build=build-fuzz
out=out/fuzz
seconds=30
while [ $# -gt 0 ]; do
  case "$1" in
    --build) build="$2"; shift 2 ;;
    --out) out="$2"; shift 2 ;;
    --seconds) seconds="$2"; shift 2 ;;
    *) echo "tests/fuzz/run.sh: unknown option $1" >&2; exit 64 ;;
  esac
done

targets=(config calibration tzif posix_tz_rule ptpip gphoto2_choices http_range http_query)
seeds="$out/seeds"
mkdir -p "$seeds" "$out/artifacts"
"$build/tests/fuzz/fuzz_make_seeds" "$seeds"
cp "$here/config/skyprobed.example.json" "$seeds/config/example.json"
for zone in UTC Europe/Zurich America/St_Johns Australia/Lord_Howe Asia/Kolkata Pacific/Apia; do
  if [ -f "/usr/share/zoneinfo/$zone" ]; then cp "/usr/share/zoneinfo/$zone" "$seeds/tzif/${zone//\//_}"; fi
done

export ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1
for t in "${targets[@]}"; do
  corpus="$out/corpus/$t"
  mkdir -p "$corpus"
  log="$out/$t.log"
  echo "== fuzz_$t: $seconds s" >&2
  # -timeout: one input taking longer than 10 s is a hang; -rss_limit_mb bounds memory per input.
  if ! "$build/tests/fuzz/fuzz_$t" -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 -max_len=65536 \
      -print_final_stats=1 -artifact_prefix="$out/artifacts/fuzz_$t-" \
      "$corpus" "$seeds/$t" > "$log" 2>&1; then
    tail -n 40 "$log" >&2
    echo "fuzz_$t FAILED (input in $out/artifacts/, log $log)" >&2
    exit 1
  fi
  runs=$(grep -o 'stat::number_of_executed_units: *[0-9]*' "$log" | awk '{s += $2} END {print s + 0}')
  echo "fuzz $t runs=$runs seconds=$seconds corpus=$(ls "$corpus" | wc -l)"
done
