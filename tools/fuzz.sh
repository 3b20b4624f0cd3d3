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
# The targets run side by side, one per core (each is single-threaded), each for its own --seconds.
fuzz_one() {
  local target=$1 bin=$build/tests/fuzz/$1 work=$build/corpus/$1
  mkdir -p "$work" "$build/artifacts"
  echo "fuzz.sh: $target for ${seconds} s"
  if ! "$bin" -max_total_time="$seconds" -timeout=5 -rss_limit_mb=2048 -max_len=4096 -print_final_stats=1 \
       -artifact_prefix="$build/artifacts/$target-" "$work" "tests/fuzz/corpus/$target" \
       > "$build/$target.log" 2>&1; then
    echo "fuzz.sh: $target FOUND A PROBLEM ($build/$target.log, $build/artifacts/):" >&2
    grep -E "ERROR|SUMMARY|Abort|deadly|crash-|timeout-|leak-" "$build/$target.log" | head -20 >&2
    return 1
  fi
  echo "fuzz.sh: $target: $(grep -E "stat::number_of_executed_units|stat::new_units_added" "$build/$target.log" | tr -s ' ' | tr '\n' ' ')"
  if [ "$merge" = 1 ]; then
    "$bin" -merge=1 "tests/fuzz/corpus/$target" "$work" > /dev/null 2>&1
  fi
}
targets=(fuzz_engine_messages fuzz_config)
for target in "${targets[@]}"; do
  [ -x "$build/tests/fuzz/$target" ] || { echo "fuzz.sh: $build/tests/fuzz/$target not built: run 'make sanitize' (or 'make fuzz')" >&2; exit 2; }
done
pids=()
for target in "${targets[@]}"; do
  fuzz_one "$target" &
  pids+=($!)
done
status=0
for p in "${pids[@]}"; do
  wait "$p" || status=1
done
exit $status
