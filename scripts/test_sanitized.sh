#!/usr/bin/env bash
# Configures and builds the `asan` preset (AddressSanitizer + UndefinedBehaviorSanitizer,
# RelWithDebInfo, build-asan/) and runs the test suite on it. Prints how long the build
# and the tests took.
#
#   scripts/test_sanitized.sh [JOBS]        (JOBS default: nproc)
#
# LeakSanitizer is used when it works here (it needs ptrace-like access that some
# containers deny); UBSan stops at the first error with a stack trace.
set -euo pipefail
cd "$(dirname "$0")/.."
jobs=${1:-$(nproc)}

start=$(date +%s)
cmake --preset asan
cmake --build --preset asan -j"$jobs"
built=$(date +%s)

# Does LeakSanitizer work here? A tiny program that leaks on purpose must be reported.
probe_dir=$(mktemp -d)
trap 'rm -rf "$probe_dir"' EXIT
printf '#include <cstdlib>\nvoid* volatile p;\nint main() { p = std::malloc(64); p = nullptr; return 0; }\n' >"$probe_dir/leak.cpp"
leaks=0
if ${CXX:-c++} -fsanitize=address -g "$probe_dir/leak.cpp" -o "$probe_dir/leak" 2>/dev/null; then
  probe=$(ASAN_OPTIONS=detect_leaks=1 "$probe_dir/leak" 2>&1 || true)  # exits 1 when the leak is found
  [[ $probe == *"LeakSanitizer: detected memory leaks"* ]] && leaks=1
fi
[[ $leaks == 1 ]] || echo "note: LeakSanitizer does not work here; running with detect_leaks=0"

export ASAN_OPTIONS="detect_leaks=$leaks:abort_on_error=1:strict_string_checks=1"
export UBSAN_OPTIONS="halt_on_error=1:print_stacktrace=1"
status=0
ctest --test-dir build-asan --output-on-failure -j"$jobs" --timeout 1800 || status=$?
done_at=$(date +%s)

echo "sanitized build: $((built - start)) s, tests: $((done_at - built)) s, total: $((done_at - start)) s" \
  "(ASAN_OPTIONS=$ASAN_OPTIONS)"
exit $status
