#!/usr/bin/env bash
# From a fresh machine: install the dependencies, build, and run the built-in demo.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release
cmake --build build -j"$(nproc)"
./build/apps/cli/skelarap demo "${1:-out/demo}"
