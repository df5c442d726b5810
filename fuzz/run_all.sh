#!/usr/bin/env bash
# Runs every libFuzzer target for SECONDS each (default 60), one after the other, and
# prints the executions per target from libFuzzer's final stats.
#
#   fuzz/run_all.sh [SECONDS] [BUILD_DIR]      (BUILD_DIR default: build-fuzz)
#
# Configures the fuzz build first when it is missing (clang, RelWithDebInfo: the `fuzz`
# preset's settings, so `cmake --preset fuzz && cmake --build --preset fuzz` builds the same
# BUILD_DIR) and brings it up to date (-j2; the build's errors are printed when it
# fails). The seeds in fuzz/corpus/<target>/ are only read: new inputs go to
# BUILD_DIR/fuzz-work/<target>/, crashing inputs to BUILD_DIR/fuzz-work/artifacts/ (keep
# them as regression data in tests/regression_inputs/). Exit status 1 when a target found
# a crash, leak or timeout.
#
# Environment: FUZZ_TARGETS="obj ply" to run only some; FUZZ_ARGS for extra libFuzzer
# flags. The targets run one after the other, each on one thread for the library: the
# harness caps oneTBB at one thread (skelarap::ThreadLimit in fuzz_common.h; TBB reads no
# environment variable for it), so nothing here sets a thread count. libFuzzer's own
# RSS-limit thread only sleeps.
set -uo pipefail

seconds=${1:-60}
root=$(cd "$(dirname "$0")/.." && pwd)
build=${2:-$root/build-fuzz}
work=$build/fuzz-work
read -r -a targets <<<"${FUZZ_TARGETS:-obj off ply stl constraints skeleton}"

if [[ ! -f $build/CMakeCache.txt ]]; then
  echo "== configuring the fuzz build in $build"
  CC=${CC:-clang} CXX=${CXX:-clang++} cmake -S "$root" -B "$build" -DCMAKE_BUILD_TYPE=RelWithDebInfo \
    -DSKELARAP_BUILD_FUZZERS=ON -DSKELARAP_BUILD_TESTS=OFF -DSKELARAP_BUILD_BENCH=OFF \
    -DSKELARAP_BUILD_APPS=OFF -DSKELARAP_BUILD_VIEWER=OFF -DSKELARAP_BUILD_PYTHON=OFF >/dev/null || exit 2
fi
# Always brought up to date (a no-op when it is), so that a changed library is fuzzed.
echo "== building the fuzz targets in $build"
cmake --build "$build" -j2 >"$build/fuzz-build.log" 2>&1 ||
  { grep -E "error|Error" "$build/fuzz-build.log" | head -20; echo "build failed (log: $build/fuzz-build.log)"; exit 2; }

# LeakSanitizer needs ptrace-like access some containers deny; use it where it works.
leaks=1
if ! ASAN_OPTIONS=detect_leaks=1 "$build/fuzz/fuzz_${targets[0]}" -runs=0 "$root/fuzz/corpus/${targets[0]}" \
     >/dev/null 2>&1; then
  leaks=0
  echo "note: LeakSanitizer does not work here; running with detect_leaks=0"
fi
export ASAN_OPTIONS=detect_leaks=$leaks:abort_on_error=1:symbolize=1
export UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1

mkdir -p "$work/artifacts"
status=0
summary=()
for t in "${targets[@]}"; do
  exe=$build/fuzz/fuzz_$t
  if [[ ! -x $exe ]]; then
    summary+=("$(printf '%-12s %12s %10s %8s  %s' "$t" - - - "not built")")
    status=1
    continue
  fi
  mkdir -p "$work/$t"
  log=$work/$t.log
  echo "== fuzz_$t for ${seconds}s (log: $log)"
  # shellcheck disable=SC2086
  "$exe" -max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 -max_len=8192 -print_final_stats=1 \
    -detect_leaks=$leaks -artifact_prefix="$work/artifacts/${t}-" ${FUZZ_ARGS:-} \
    "$work/$t" "$root/fuzz/corpus/$t" >"$log" 2>&1
  rc=$?
  execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)
  rate=$(sed -n 's/^stat::average_exec_per_sec: *//p' "$log" | tail -1)
  units=$(sed -n 's/^stat::new_units_added: *//p' "$log" | tail -1)
  if [[ -z $execs ]]; then  # stats missing: take the last "#N" status line
    execs=$(grep -oE '^#[0-9]+' "$log" | tail -1 | tr -d '#')
  fi
  result=ok
  if [[ $rc -ne 0 ]]; then
    status=1
    artifact=$(grep -oE "Test unit written to [^ ]+" "$log" | tail -1 | sed 's/Test unit written to //')
    kind=$(grep -oE "ERROR: (AddressSanitizer|LeakSanitizer|UndefinedBehaviorSanitizer|libFuzzer): [a-zA-Z_ -]+" "$log" |
      head -1 | sed 's/^ERROR: //')
    [[ -z $kind ]] && kind=$(grep -m1 -E "runtime error|fuzz invariant violated|uncaught exception|deadly signal" "$log")
    result="FOUND (rc $rc): ${kind:-see log} ${artifact:+-> $artifact}"
  fi
  summary+=("$(printf '%-12s %12s %10s %8s  %s' "$t" "${execs:-?}" "${rate:-?}" "${units:-?}" "$result")")
done

echo
printf '%-12s %12s %10s %8s  %s\n' target executions exec/s new result
printf '%s\n' "${summary[@]}"
exit $status
