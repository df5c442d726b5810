#!/usr/bin/env bash
# Builds the bench (Release), runs the protocol of ../shared/bench/PROTOCOL.md, the paper's
# experiments (data/experiments.json) and the parameter sweep (data/sweep.json), and writes
# docs/results.md with scripts/make_results.py. The raw JSON lines stay in out/results/.
#
#   bash scripts/make_results.sh
#
# Environment:
#   BUILD_DIR       build folder (default: build)
#   SKELARAP_SHARED the shared folder with meshes/ and bench/ (default: ../shared)
#   JOBS            parallel build jobs (default: 2)
#   MAX_VERTICES    skip protocol capsules larger than this (default: all)
#   PIN_CPUS        run the bench under `taskset -c $PIN_CPUS`; the library's parallel
#                   loops (oneTBB) then use only those cores. Default 0: one core, which
#                   gives stable time ratios on a shared machine (on two busy shared cores
#                   the 5k cactus's skeleton overhead moved between -5% and +35% from run to
#                   run, pinned it stays within a percent). PIN_CPUS= (empty): not pinned.
#   SKIP_SWEEP=1    do not run the sweep
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
cd "$root"
build="${BUILD_DIR:-build}"
shared="$(cd "${SKELARAP_SHARED:-$root/../shared}" && pwd)"
jobs="${JOBS:-2}"
cores="$(nproc --all)"  # --all: plain nproc honours OMP_NUM_THREADS
pin=()
threads="library default (oneTBB, $cores cores; small loops run serially, see src/detail/parallel.h)"
PIN_CPUS="${PIN_CPUS-0}"
if [ -n "$PIN_CPUS" ] && command -v taskset > /dev/null; then
  pin=(taskset -c "$PIN_CPUS")
  threads="pinned to CPU(s) $PIN_CPUS (taskset)"
fi
out="out/results"
mkdir -p "$out" docs

cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=Release > "$out/cmake.log"
cmake --build "$build" -j"$jobs" --target skelarap_bench
bench="${pin[*]:+${pin[*]} }$build/bench/skelarap_bench"

load="$(cut -d' ' -f1-3 /proc/loadavg)"
protocol_cmd="$bench --shared $shared${MAX_VERTICES:+ --max-vertices $MAX_VERTICES}"
experiments_cmd="$bench --shared $shared --experiments data/experiments.json"
sweep_cmd="$bench --shared $shared --experiments data/sweep.json"
echo "protocol ..." >&2
$protocol_cmd > "$out/protocol.jsonl"
echo "experiments ..." >&2
$experiments_cmd > "$out/experiments.jsonl"
convergence_cmd="$bench --shared $shared --experiments data/convergence.json --convergence 3000"
echo "convergence ..." >&2
$convergence_cmd > "$out/convergence.jsonl"
resolution_cmd="$bench --shared $shared --experiments data/cactus_resolution.json --timing-rounds 0"
echo "resolution ..." >&2
$resolution_cmd > "$out/resolution.jsonl"
drags_cmd="$bench --shared $shared --drags 1000"
echo "drags ..." >&2
$drags_cmd > "$out/drags.jsonl"
sweep_arg=()
if [ "${SKIP_SWEEP:-0}" != 1 ]; then
  echo "sweep ..." >&2
  $sweep_cmd > "$out/sweep.jsonl"
  sweep_arg=(--sweep "$out/sweep.jsonl")
fi

{
  echo "cmake -S . -B $build -DCMAKE_BUILD_TYPE=Release && cmake --build $build -j$jobs --target skelarap_bench"
  echo "$protocol_cmd > $out/protocol.jsonl" | sed "s#$shared#../shared#g"
  echo "$experiments_cmd > $out/experiments.jsonl" | sed "s#$shared#../shared#g"
  echo "$convergence_cmd > $out/convergence.jsonl" | sed "s#$shared#../shared#g"
  echo "$resolution_cmd > $out/resolution.jsonl" | sed "s#$shared#../shared#g"
  echo "$drags_cmd > $out/drags.jsonl" | sed "s#$shared#../shared#g"
  [ "${SKIP_SWEEP:-0}" != 1 ] && echo "$sweep_cmd > $out/sweep.jsonl" | sed "s#$shared#../shared#g"
  echo "python3 scripts/make_results.py --protocol $out/protocol.jsonl --experiments $out/experiments.jsonl --convergence $out/convergence.jsonl --resolution $out/resolution.jsonl --drags $out/drags.jsonl --sweep $out/sweep.jsonl --experiments-spec data/experiments.json -o docs/results.md"
} > "$out/commands.txt"

cpu="$(bash scripts/cpu_description.sh)"
compiler="$(grep -m1 '^CMAKE_CXX_COMPILER:' "$build/CMakeCache.txt" | cut -d= -f2-)"
compiler="$("${compiler:-c++}" --version | head -1)"
commit="$(git rev-parse --short HEAD 2>/dev/null || echo unknown)"
if [ -n "$(git status --porcelain 2>/dev/null)" ]; then commit="$commit with uncommitted changes"; fi
python3 - "$out/machine.json" <<EOF
import json, sys
json.dump({"date": "$(date -u '+%Y-%m-%d %H:%M')", "cpu": "$cpu", "nproc": "$cores",
           "threads": "$threads", "load": "$load (shared machine)",
           "compiler": "$compiler", "build_type": "Release ($build)", "commit": "$commit"},
          open(sys.argv[1], "w"), indent=1)
EOF

python3 scripts/make_results.py --protocol "$out/protocol.jsonl" --experiments "$out/experiments.jsonl" \
  --convergence "$out/convergence.jsonl" --resolution "$out/resolution.jsonl" --drags "$out/drags.jsonl" "${sweep_arg[@]}" --experiments-spec data/experiments.json --machine "$out/machine.json" \
  --commands "$out/commands.txt" -o docs/results.md
