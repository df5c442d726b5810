#!/usr/bin/env bash
# Installs the build tree into a temporary prefix, then configures, builds and runs
# examples/consumer against it with find_package(skelarap).
set -euo pipefail
build_dir=$1
source_dir=$2
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
cmake --install "$build_dir" --prefix "$work/prefix" > "$work/install.log"
test -x "$work/prefix/bin/skelarap"
test -f "$work/prefix/include/skelarap/deformer.h"
cmake -S "$source_dir/examples/consumer" -B "$work/build" -DCMAKE_PREFIX_PATH="$work/prefix" -DCMAKE_BUILD_TYPE=Release > "$work/configure.log"
cmake --build "$work/build" -j2 > "$work/build.log"
"$work/build/bend_capsule"
