#!/usr/bin/env bash
# Runs the libFuzzer targets of tests/fuzz (built by `make sanitize` in build-asan,
# or in $RETHERM_FUZZ_BUILD)
# for a bounded time each, seeded with the corpus kept in the repository.
# New inputs go to <build>/corpus/<target> (--merge adds the interesting
# ones to the repository's corpus); a crash, hang (> 5 s per input), leak or
# sanitizer report leaves its input in <build>/artifacts/ and exits 1.
#   bash tools/fuzz.sh [--seconds N] [--merge]     (default 20 s per target)
set -euo pipefail
cd "$(dirname "$0")/.."
seconds=20
merge=0
while [ $# -gt 0 ]; do
  case "$1" in
    --seconds) seconds="$2"; shift 2 ;;
    --merge) merge=1; shift ;;
    -h|--help) sed -n '2,8p' "$0"; exit 0 ;;
    *) echo "fuzz.sh: unknown argument $1 (see --help)" >&2; exit 2 ;;
  esac
done
build="${RETHERM_FUZZ_BUILD:-build-asan}"
status=0
for target in fuzz_engine_messages fuzz_config; do
  bin=$build/tests/fuzz/$target
  [ -x "$bin" ] || { echo "fuzz.sh: $bin not built: run 'make sanitize' (or 'make fuzz')" >&2; exit 2; }
  work=$build/corpus/$target
  mkdir -p "$work" "$build/artifacts"
  echo "fuzz.sh: $target for ${seconds} s"
  if ! "$bin" -max_total_time="$seconds" -timeout=5 -rss_limit_mb=2048 -max_len=4096 -print_final_stats=1 \
       -artifact_prefix="$build/artifacts/$target-" "$work" "tests/fuzz/corpus/$target" \
       > "$build/$target.log" 2>&1; then
    echo "fuzz.sh: $target FOUND A PROBLEM ($build/$target.log, $build/artifacts/):" >&2
    grep -E "ERROR|SUMMARY|Abort|deadly|crash-|timeout-|leak-" "$build/$target.log" | head -20 >&2
    status=1
  else
    grep -E "stat::number_of_executed_units|stat::new_units_added|cov: " "$build/$target.log" | tail -3
  fi
  if [ "$merge" = 1 ]; then
    "$bin" -merge=1 "tests/fuzz/corpus/$target" "$work" > /dev/null 2>&1
  fi
done
exit $status
