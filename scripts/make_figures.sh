#!/usr/bin/env bash
# Paper-style figure strips: rest | LSE | ARAP | skeleton-ARAP | skeleton edges, with
# one camera for all panels, rendered offscreen (no display needed) by
# `skelarap render --panels`.
#
#   scripts/make_figures.sh
#       cactus and horse, from data/{cactus,horse}.{constraints,skeleton}.json and the
#       meshes in ../shared/meshes; the capsule bend of ../shared/bench when those
#       files are missing.
#   scripts/make_figures.sh NAME MESH CONSTRAINTS SKELETON [UP [WxH]]
#       one figure, docs/figures/NAME.png (UP: the model's up axis, x|y|z).
#
# Environment: SKELARAP (the CLI; default: build*/apps/cli/skelarap, then PATH),
# OUT (default docs/figures), ITERATIONS (default 50), SKELARAP_SHARED (../shared).
set -euo pipefail

root=$(cd "$(dirname "$0")/.." && pwd)
shared=${SKELARAP_SHARED:-$root/../shared}
out=${OUT:-$root/docs/figures}
iterations=${ITERATIONS:-50}

find_cli() {
  if [ -n "${SKELARAP:-}" ]; then echo "$SKELARAP"; return; fi
  local c
  for c in "$root"/build/apps/cli/skelarap "$root"/build*/apps/cli/skelarap; do
    if [ -x "$c" ] && "$c" render --help >/dev/null 2>&1; then echo "$c"; return; fi
  done
  if command -v skelarap >/dev/null 2>&1; then command -v skelarap; return; fi
  echo "make_figures.sh: no skelarap CLI with the render command; build with the viewer or set SKELARAP" >&2
  exit 1
}

cli=$(find_cli)
mkdir -p "$out"

# figure NAME MESH CONSTRAINTS SKELETON UP SIZE
figure() {
  local name=$1 mesh=$2 constraints=$3 skeleton=$4 up=${5:-z} size=${6:-400x500}
  local f
  for f in "$mesh" "$constraints" "$skeleton"; do
    if [ ! -f "$f" ]; then echo "make_figures.sh: $name: missing $f" >&2; return 1; fi
  done
  "$cli" render "$mesh" -c "$constraints" -s "$skeleton" -n "$iterations" --up "$up" --size "$size" \
    --frame union --panels rest,lse,arap,skeleton-arap,skeleton-edges -o "$out/$name.png"
}

if [ $# -gt 0 ]; then
  if [ $# -lt 4 ]; then
    sed -n '2,15p' "$0" | sed 's/^# \{0,1\}//' >&2
    exit 2
  fi
  figure "$@"
  exit 0
fi

made=0
if [ -f "$root/data/cactus.constraints.json" ] && [ -f "$root/data/cactus.skeleton.json" ]; then
  figure cactus "$shared/meshes/cactus.off" "$root/data/cactus.constraints.json" "$root/data/cactus.skeleton.json" y 400x500
  made=$((made + 1))
fi
if [ -f "$root/data/horse.constraints.json" ] && [ -f "$root/data/horse.skeleton.json" ]; then
  figure horse "$shared/meshes/horse_tri.off" "$root/data/horse.constraints.json" "$root/data/horse.skeleton.json" y 500x400
  made=$((made + 1))
fi
if [ "$made" -lt 2 ]; then
  echo "make_figures.sh: cactus/horse data missing in data/; rendering the capsule bend" >&2
  figure capsule "$shared/bench/meshes/capsule_1794.off" "$shared/bench/capsule_bend.constraints.json" \
    "$shared/bench/capsule.skeleton.json" z 320x500
fi
