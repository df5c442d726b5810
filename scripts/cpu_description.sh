#!/usr/bin/env bash
# Prints the CPU as the reports' machine line gives it: its model name, clock and the SIMD
# levels that the hand-written kernels choose between at run time (AVX-512F, AVX2 + FMA):
#   AMD EPYC, 2445 MHz, SIMD: avx2 fma (no avx512f)
# The VMs differ: the same source's pinned 4,034-vertex ARAP iteration took 0.259 ms on
# session 27's VM and 0.425 ms on session 29's (AVX2, no AVX-512), so reports from
# different VMs compare only through their same-run ratios.
set -euo pipefail
model="$(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2- | sed 's/^ *//')"
mhz="$(grep -m1 'cpu MHz' /proc/cpuinfo | cut -d: -f2- | sed 's/^ *//; s/\..*//')"
flags=" $(grep -m1 '^flags' /proc/cpuinfo | cut -d: -f2-) "
simd=""
for f in avx512f avx2 fma; do [[ $flags == *" $f "* ]] && simd+="$f "; done
[[ $flags == *" avx512f "* ]] || simd+="(no avx512f)"
echo "$model, ${mhz:-?} MHz, SIMD: ${simd% }"
