#!/usr/bin/env bash
# Installs the Debian packages skelarap builds and tests with. Used by the README and by .ci/run.
#   bash scripts/install-deps.sh          the build, the tests, the viewer
#   bash scripts/install-deps.sh --bench  also matplotlib, for scripts/make_speed_report.sh
set -euo pipefail
packages=(
  build-essential cmake pkg-config
  libeigen3-dev            # dense and sparse linear algebra
  libsuitesparse-dev       # CHOLMOD sparse Cholesky
  libmetis-dev             # fill-reducing ordering for CHOLMOD
  libembree-dev            # ray casting for the skeleton correlation
  libassimp-dev            # scene formats: glTF, FBX, COLLADA, ...
  libcgal-dev              # skeleton extraction (mean curvature flow); also bench/cgal_bench
  libtbb-dev               # parallel loops of the local step
  nlohmann-json3-dev       # constraints, skeletons, reports
  libcli11-dev             # command-line parsing
  libgtest-dev             # tests
  libbenchmark-dev         # not required; kept for micro-benchmarks
  libglfw3-dev libimgui-dev libstb-dev  # viewer (skelarap view / render): window, UI, PNG
  libopengl-dev libegl1-mesa-dev libgl1-mesa-dri  # OpenGL 3.3 + EGL (offscreen on Mesa llvmpipe)
  xvfb xauth               # viewer tests: a virtual display (xvfb-run)
  pybind11-dev python3-dev python3-numpy  # the Python module (python/)
)
if [ "${1:-}" = --bench ]; then
  packages+=(
    python3-matplotlib     # the plot of scripts/make_speed_report.sh (docs/figures/speed.png)
  )
fi
SUDO=""
if [ "$(id -u)" != 0 ]; then SUDO=sudo; fi
missing=()
for p in "${packages[@]}"; do
  dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  export DEBIAN_FRONTEND=noninteractive
  $SUDO apt-get update -qq
  $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi
echo "dependencies: ok"
