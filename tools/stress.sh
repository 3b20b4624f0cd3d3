#!/usr/bin/env bash
# `make stress N=20`: the suites over LCM (ctest labels lcm and browser) of the Release build N times in a
# row, no ctest re-run, each run's JUnit file and test events in build/stress/run-NN; then the table of
# tools/test_summary.py --stress: per suite the runs it failed in, the failures no stall the witness saw
# explains, and the attempts repeated after one it saw.
#   bash tools/stress.sh [N]      (default 20; about 5 minutes a run on 2 cores)
# Exit status: 0 no run failed, 1 otherwise, 2 bad usage.
set -uo pipefail
cd "$(dirname "$0")/.."
case "${1:-20}" in
  -h|--help) sed -n '2,7p' "$0"; exit 0 ;;
  ''|*[!0-9]*) echo "stress.sh: N must be a whole number, not '$1'" >&2; exit 2 ;;
esac
n=${1:-20}
root=$PWD/build/stress
rm -rf "$root"
mkdir -p "$root"
for k in $(seq 1 "$n"); do
  run=$(printf "%s/run-%02d" "$root" "$k")
  mkdir -p "$run"
  t0=$(date +%s)
  (cd build && RETHERM_TEST_EVENTS="$run/events.jsonl" ctest -L "lcm|browser" -j 2 --output-on-failure \
      --output-junit "$run/ctest-junit.xml" > "$run/ctest.log" 2>&1)
  rc=$?
  echo "stress: run $k of $n: $( [ $rc -eq 0 ] && echo passed || echo "FAILED (see $run/ctest.log)" ) in $(( $(date +%s) - t0 )) s"
done
.venv/bin/python tools/test_summary.py --stress "$root" | tee "$root/table.txt"
exit "${PIPESTATUS[0]}"
