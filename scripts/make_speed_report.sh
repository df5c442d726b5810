#!/usr/bin/env bash
# Speed report of skelarap against CGAL: builds skelarap_bench and cgal_bench (Release),
# runs the protocol of ../shared/bench/PROTOCOL.md with
#   skelarap_bench --methods arap arap-plain skeleton-arap arap-volume
#   cgal_bench                          (skelarap ARAP and CGAL ARAP, one run, alternating)
#   cgal_bench on capsule_4034 up to 3000 iterations (do both converge to the same shape?)
#   cgal_bench --cgal-anchors control up to 4034 vertices (the other way to fix anchors)
# and writes docs/speed.md and docs/figures/speed.png with scripts/make_speed_report.py.
# This script is the single source of those two files: rerun it, do not edit them.
# The raw JSON lines stay in out/speed/.
#
#   bash scripts/make_speed_report.sh
#
# Needs libcgal-dev (cgal_bench; `scripts/install-deps.sh` installs it) and
# python3-matplotlib (the plot; gnuplot is used when matplotlib is missing;
# `scripts/install-deps.sh --bench` installs it).
#
# Environment:
#   BUILD_DIR        build folder (default: build)
#   SKELARAP_SHARED  the shared folder with bench/ (default: ../shared)
#   JOBS             parallel build jobs (default: 2)
#   MAX_VERTICES     skip capsules larger than this (default: all)
#   PIN_CPUS         run the benches under `taskset -c $PIN_CPUS` (default: not pinned, so
#                    skelarap's parallel local step uses every core, as in use)
#   TIMING_ROUNDS    cgal_bench timing rounds per method (default: 7)
#   SKIP_CONVERGENCE=1  do not run the 3000-iteration comparison
#   PYTHON           the python3 for the report (default: the first of python3, /usr/bin/python3
#                    that imports matplotlib)
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
cd "$root"
build="${BUILD_DIR:-build}"
shared="$(cd "${SKELARAP_SHARED:-$root/../shared}" && pwd)"
jobs="${JOBS:-2}"
cores="$(nproc --all)"
out="out/speed"
mkdir -p "$out" docs/figures

pin=()
threads="not pinned ($cores cores; skelarap's local step is parallel, CGAL's is sequential)"
if [ -n "${PIN_CPUS:-}" ] && command -v taskset > /dev/null; then
  pin=(taskset -c "$PIN_CPUS")
  threads="pinned to CPU(s) $PIN_CPUS (taskset)"
fi

cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=Release > "$out/cmake.log"
if ! grep -q "cgal_bench = available" "$out/cmake.log"; then
  echo "make_speed_report.sh: CGAL not found by CMake (apt-get install libcgal-dev, or scripts/install-deps.sh --bench)" >&2
  exit 1
fi
# cgal_bench is EXCLUDE_FROM_ALL: naming the target builds it.
cmake --build "$build" -j"$jobs" --target skelarap_bench cgal_bench

max=${MAX_VERTICES:+ --max-vertices $MAX_VERTICES}
prefix="${pin[*]:+${pin[*]} }"
skelarap_cmd="${prefix}$build/bench/skelarap_bench --shared $shared --methods arap arap-plain skeleton-arap arap-volume$max"
cgal_cmd="${prefix}$build/bench/cgal_bench --shared $shared --timing-rounds ${TIMING_ROUNDS:-7}$max"
anchors_cmd="${prefix}$build/bench/cgal_bench --shared $shared --max-vertices 4034 --cgal-anchors control --timing-rounds 1"
memory_cmd="${prefix}$build/bench/skelarap_bench --shared $shared --methods arap --timing-rounds 0$max"
convergence_cmd="${prefix}$build/bench/cgal_bench --shared $shared --min-vertices 4034 --max-vertices 4034 --checkpoints 100 300 1000 3000 --timing-rounds 1"

load="$(cut -d' ' -f1-3 /proc/loadavg)"
echo "skelarap_bench ..." >&2
$skelarap_cmd > "$out/skelarap.jsonl"
echo "skelarap_bench, ARAP alone (peak memory) ..." >&2
$memory_cmd > "$out/memory.jsonl"
echo "cgal_bench ..." >&2
$cgal_cmd > "$out/cgal.jsonl"
convergence_arg=()
if [ "${SKIP_CONVERGENCE:-0}" != 1 ]; then
  echo "cgal_bench, 3000 iterations on capsule_4034 ..." >&2
  $convergence_cmd > "$out/convergence.jsonl"
  convergence_arg=(--convergence "$out/convergence.jsonl")
fi
echo "cgal_bench, anchors as control vertices ..." >&2
$anchors_cmd > "$out/anchors_control.jsonl"
load_after="$(cut -d' ' -f1-3 /proc/loadavg)"

{
  echo "cmake -S . -B $build -DCMAKE_BUILD_TYPE=Release && cmake --build $build -j$jobs --target skelarap_bench cgal_bench"
  echo "$skelarap_cmd > $out/skelarap.jsonl"
  echo "$memory_cmd > $out/memory.jsonl"
  echo "$cgal_cmd > $out/cgal.jsonl"
  [ "${SKIP_CONVERGENCE:-0}" != 1 ] && echo "$convergence_cmd > $out/convergence.jsonl"
  echo "$anchors_cmd > $out/anchors_control.jsonl"
  echo "python3 scripts/make_speed_report.py --skelarap $out/skelarap.jsonl --memory $out/memory.jsonl --cgal $out/cgal.jsonl --convergence $out/convergence.jsonl --anchors-check $out/anchors_control.jsonl -o docs/speed.md --figure docs/figures/speed.png"
} | sed "s#$shared#../shared#g" > "$out/commands.txt"

cpu="$(bash scripts/cpu_description.sh)"
compiler="$(grep -m1 '^CMAKE_CXX_COMPILER:' "$build/CMakeCache.txt" | cut -d= -f2-)"
compiler="$("${compiler:-c++}" --version | head -1)"
cgal_version="$(dpkg-query -W -f='${Version}' libcgal-dev 2>/dev/null || echo unknown)"
commit="$(git rev-parse --short HEAD 2>/dev/null || echo unknown)"
# Changes to the sources only: not the untracked files, not this script's own outputs.
if [ -n "$(git status --porcelain --untracked-files=no -- . ':!docs/speed.md' ':!docs/figures/speed.png' 2>/dev/null)" ]; then
  commit="$commit with uncommitted changes"
fi
python3 - "$out/machine.json" <<EOF
import json, sys
json.dump({"date": "$(date -u '+%Y-%m-%d %H:%M')", "cpu": "$cpu", "nproc": "$cores", "threads": "$threads",
           "load": "$load before, $load_after after (shared machine)", "compiler": "$compiler",
           "build_type": "Release ($build)", "cgal": "libcgal-dev $cgal_version", "commit": "$commit"},
          open(sys.argv[1], "w"), indent=1)
EOF

# A python3 that has matplotlib (python3-matplotlib is for /usr/bin/python3, which a
# pyenv or venv python3 earlier in PATH does not see).
python="${PYTHON:-}"
if [ -z "$python" ]; then
  python=python3
  for p in python3 /usr/bin/python3; do
    if command -v "$p" > /dev/null && "$p" -c "import matplotlib" 2> /dev/null; then python="$p"; break; fi
  done
fi
touch "$out/report.stamp"
"$python" scripts/make_speed_report.py --skelarap "$out/skelarap.jsonl" --memory "$out/memory.jsonl" --cgal "$out/cgal.jsonl" \
  "${convergence_arg[@]}" --anchors-check "$out/anchors_control.jsonl" --machine "$out/machine.json" --commands "$out/commands.txt" \
  -o docs/speed.md --figure docs/figures/speed.png
echo "wrote docs/speed.md$( [ docs/figures/speed.png -nt "$out/report.stamp" ] && echo ' and docs/figures/speed.png')" >&2
