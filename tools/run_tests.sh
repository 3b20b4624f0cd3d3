#!/usr/bin/env bash
# `make test`: every test, each failure the first time (no ctest re-run), and a summary at the end.
#
# The order keeps what is timed apart from what loads the CPU. First the CPU-bound work, two jobs at a
# time on the 2 cores: the Release build's GoogleTests and pytest suites that start no process over LCM,
# beside the sanitizer builds (ASan + UBSan with the libFuzzer targets, clang; TSan, gcc), then the fuzzers
# and the sanitizers' GoogleTests. Then the suites over LCM, which measure the loop's timing, on an
# otherwise idle machine: the Release build's, then ASan's and TSan's. A host stall may make a test measure
# a timing figure again only after the witness saw it (tests/python/witnessed.py); every such repeat, every
# failure and every skip is in the summary (tools/test_summary.py), with each phase's time.
#
#   bash tools/run_tests.sh            (make test)
# Environment: JOBS (default 2), FUZZ_SECONDS (default 20), RETHERM_NO_SKIPS=1 (a skip fails: .ci/run).
# Exit status: 0 every phase passed, 1 otherwise.
set -uo pipefail
cd "$(dirname "$0")/.."
JOBS=${JOBS:-2}
FUZZ_SECONDS=${FUZZ_SECONDS:-20}
PY=$PWD/.venv/bin/python
OUT=$PWD/build/test-run
rm -rf "$OUT"
mkdir -p "$OUT"
export RETHERM_TEST_EVENTS=$OUT/events.jsonl
: > "$RETHERM_TEST_EVENTS"
: > "$OUT/phases.txt"
failed=0
T_START=$(date +%s.%N)

# phase NAME COMMAND...: run it, log to $OUT/NAME.log (and the terminal), record its exit status and time.
phase() {
  local name=$1
  shift
  local t0 rc
  t0=$(date +%s.%N)
  echo "=== $name: $*"
  RETHERM_TEST_PHASE=$name "$@" > >(tee "$OUT/$name.log") 2>&1
  rc=$?
  echo "$name $rc $(echo "$(date +%s.%N) - $t0" | bc)" >> "$OUT/phases.txt"
  [ "$rc" -eq 0 ] || { failed=1; echo "=== $name FAILED (exit $rc): $OUT/$name.log"; }
  return "$rc"
}

pids=()
wait_all() {
  local p
  for p in "${pids[@]}"; do
    wait "$p" || failed=1
  done
  pids=()
}

SAN_COMMON=(-G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo "-DCMAKE_CXX_FLAGS_RELWITHDEBINFO=-O1 -g1 -DNDEBUG"
            "-DCMAKE_C_FLAGS_RELWITHDEBINFO=-O1 -g1 -DNDEBUG" -DRETHERM_BUILD_PYTHON=OFF "-DPython_EXECUTABLE=$PY"
            "-DRETHERM_PY_MODULE_DIR=$PWD/build/python")
build_asan() {
  CC=clang CXX=clang++ cmake -S . -B build-asan "${SAN_COMMON[@]}" -DRETHERM_SANITIZE=address,undefined \
    -DRETHERM_BUILD_FUZZ=ON > /dev/null && cmake --build build-asan -j 2
}
# The GoogleTests whose code crosses threads (the queues, the probe lock, the apps' units): the rest are
# single-threaded, and TSan, which reports races between threads, would only build them (about a third of
# the TSan build). Every process test over LCM still runs under TSan.
TSAN_GTESTS="spsc_queue_test;probe_lock_test;engine_loop_test;engine_receiver_test;engine_publisher_test;telemetry_test;plant_cycle_test;source_arbiter_test;latency_stats_test"
build_tsan() {
  cmake -S . -B build-tsan "${SAN_COMMON[@]}" -DRETHERM_SANITIZE=thread "-DRETHERM_GTEST_ONLY=$TSAN_GTESTS" > /dev/null &&
    cmake --build build-tsan -j 2
}
ASAN_ENV=(RETHERM_SANITIZED=address ASAN_OPTIONS=detect_leaks=1:abort_on_error=0
          UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1)
TSAN_ENV=(RETHERM_SANITIZED=thread TSAN_OPTIONS=halt_on_error=1:second_deadlock_stack=1)
# run_ctest DIR JUNIT ARGS...: ctest in DIR (with the sanitizer's environment for build-asan, build-tsan),
# its JUnit file in $OUT
run_ctest() {
  local dir=$1 junit=$2 envs=()
  shift 2
  case "$dir" in
    build-asan) envs=("${ASAN_ENV[@]}") ;;
    build-tsan) envs=("${TSAN_ENV[@]}") ;;
  esac
  (cd "$dir" && env "${envs[@]}" ctest --output-on-failure --output-junit "$OUT/$junit" "$@")
}

phase setup make -s setup || { "$PY" tools/test_summary.py --phases "$OUT/phases.txt"; exit 1; }
phase lint make -s lint
phase build make -s build || { "$PY" tools/test_summary.py --phases "$OUT/phases.txt"; exit 1; }

# CPU-bound, packed on the 2 cores: the Release tests that time nothing (-j 2, at normal priority) beside the
# two sanitizer chains at nice 19 (each build, then its GoogleTests; ASan's then the bounded fuzzing, back at
# normal priority: a time-bounded run must not lose its CPU). Before 2026-12-25 the builds ran at normal priority
# beside a -j 1 test run and the wheel test's nice-19 compile got no CPU until they ended: 20m34s in all.
step() {  # step NAME COMMAND...: one step of a chain: logged to $OUT/NAME.log, its status and time recorded
  local name=$1 t0 rc
  shift
  t0=$(date +%s.%N)
  RETHERM_TEST_PHASE=$name "$@" > "$OUT/$name.log" 2>&1
  rc=$?
  echo "$name $rc $(echo "$(date +%s.%N) - $t0" | bc)" >> "$OUT/phases.txt"
  return "$rc"
}
chain_asan() {
  renice -n 19 -p "$BASHPID" > /dev/null 2>&1 || true
  step asan-build build_asan || return 1
  local rc=0
  step ctest-asan-gtest run_ctest build-asan asan-gtest.xml -L gtest -j 1 || rc=1
  renice -n 0 -p "$BASHPID" > /dev/null 2>&1 || true
  step fuzz bash tools/fuzz.sh --seconds "$FUZZ_SECONDS" || rc=1
  return "$rc"
}
chain_tsan() {
  renice -n 19 -p "$BASHPID" > /dev/null 2>&1 || true
  step tsan-build build_tsan && step ctest-tsan-gtest run_ctest build-tsan tsan-gtest.xml -L gtest -j 1
}
chain_asan &
pids+=($!)
echo "=== asan-build, ctest-asan-gtest, fuzz (in the background, the build at nice 19)"
chain_tsan &
pids+=($!)
echo "=== tsan-build, ctest-tsan-gtest (in the background, at nice 19)"
phase ctest-release-offline run_ctest build release-offline.xml -LE "lcm|browser" -j "$JOBS"
wait_all

# The suites over LCM, alone on the machine.
phase ctest-release-lcm run_ctest build release-lcm.xml -L "lcm|browser" -j "$JOBS"
phase ctest-asan-lcm run_ctest build-asan asan-lcm.xml -L lcm -j "$JOBS"
phase ctest-tsan-lcm run_ctest build-tsan tsan-lcm.xml -L lcm -j "$JOBS"

echo "wall-clock 0 $(echo "$(date +%s.%N) - $T_START" | bc)" >> "$OUT/phases.txt"
"$PY" tools/test_summary.py --phases "$OUT/phases.txt" --events "$RETHERM_TEST_EVENTS" \
  --junit "Release (no LCM)=$OUT/release-offline.xml" --junit "Release over LCM=$OUT/release-lcm.xml" \
  --junit "ASan+UBSan GoogleTests=$OUT/asan-gtest.xml" --junit "ASan+UBSan over LCM=$OUT/asan-lcm.xml" \
  --junit "TSan GoogleTests=$OUT/tsan-gtest.xml" --junit "TSan over LCM=$OUT/tsan-lcm.xml" | tee "$OUT/summary.txt"
summary_rc=${PIPESTATUS[0]}
[ "$failed" -eq 0 ] && [ "$summary_rc" -eq 0 ]
