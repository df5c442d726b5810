#!/usr/bin/env bash
# Installs the build tree into a temporary prefix, then configures, builds and runs
# examples/consumer (its three programs, and drag on bad input) against it with
# find_package(skelarap); with a Python interpreter
# as the third argument, also imports the installed Python module and bends a capsule.
set -euo pipefail
build_dir=$1
source_dir=$2
python=${3:-}
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cmake --install "$build_dir" --prefix "$work/prefix" > "$work/install.log"
test -x "$work/prefix/bin/skelarap"
test -f "$work/prefix/include/skelarap/deformer.h"
cmake -S "$source_dir/examples/consumer" -B "$work/build" -DCMAKE_PREFIX_PATH="$work/prefix" -DCMAKE_BUILD_TYPE=Release > "$work/configure.log"
cmake --build "$work/build" -j2 > "$work/build.log"
"$work/build/bend_capsule"
"$work/build/three_methods"
"$work/build/drag" "$work/bent.obj"
test -s "$work/bent.obj"
# Bad input gets the library's message and exit 1, and no output.
if "$work/build/drag" "$source_dir/README.md" "$work/none.json" "$work/bad.obj" 2> "$work/drag.err"; then exit 1; fi
grep -q "error: " "$work/drag.err"
test ! -e "$work/bad.obj"
# A program built for a newer instruction set than the library's baseline x86-64 (AVX2's
# 32-byte alignment switches Eigen to its own aligned allocator unless the package's
# definitions say otherwise): the same results, no crash at the first freed matrix.
if grep -qw avx2 /proc/cpuinfo 2> /dev/null; then
  cmake -S "$source_dir/examples/consumer" -B "$work/build-avx2" -DCMAKE_PREFIX_PATH="$work/prefix" -DCMAKE_BUILD_TYPE=Release \
    "-DCMAKE_CXX_FLAGS=-mavx2 -mfma" > "$work/configure-avx2.log"
  cmake --build "$work/build-avx2" -j2 > "$work/build-avx2.log"
  "$work/build/three_methods" | sed 's/set-up.*//' > "$work/baseline.txt"
  "$work/build-avx2/three_methods" | sed 's/set-up.*//' > "$work/avx2.txt"
  diff "$work/baseline.txt" "$work/avx2.txt"
  "$work/build-avx2/drag" "$work/bent-avx2.obj"
fi
if [ -n "$python" ]; then
  module=$(compgen -G "$work/prefix/lib/python3*/dist-packages/skelarap*.so" | head -1)
  test -n "$module"
  module_dir=$(dirname "$module")
  PYTHONPATH="$module_dir" "$python" -c "
import skelarap as sk
capsule = sk.make_capsule()
bend = sk.parse_constraints('{\"groups\": [{\"name\": \"base\", \"select\": {\"box\": {\"min\": [-2,-2,-2], \"max\": [2,2,0]}}}, {\"name\": \"top\", \"select\": {\"box\": {\"min\": [-2,-2,8], \"max\": [2,2,10]}}, \"translate\": [5,0,-3]}]}')
r = sk.deform(capsule, bend)
assert r.handle_error < 1e-9 and r.volume_error > 0.01, r.report()
print('python module: arap volume error %.4f' % r.volume_error)
"
fi
