#!/usr/bin/env bash
# Installs the Debian 12 packages MVS2 needs to build, test and run, and the pinned npm package of the report
# viewer (three.js, into pipelines/pipeline/viewer/node_modules). Idempotent: when everything is present it only
# checks (no apt-get update, no npm, no output). Run as root or with sudo available.
#   scripts/install_deps.sh              everything: build, run, tests and benchmarks
#   scripts/install_deps.sh --no-tests   only what building and running mvs2 / mvs2-pipeline need (the demo)
set -euo pipefail

PACKAGES=(
  # toolchain
  cmake g++ make ccache pkg-config
  # core: geometry
  libeigen3-dev
  # colmap_plugin: the colmap binary for SfM, undistortion and meshing; OpenCV for images; Ceres for the
  # similarity alignment of SfM models; Boost for command lines
  colmap libopencv-dev libceres-dev libboost-program-options-dev
  # colmap_plugin: image files read and written with the codec libraries directly (image_codecs.h), so that
  # `mvs2` does not load OpenCV's imgcodecs
  libpng-dev libjpeg-dev libtiff-dev
  # colmap_plugin: reads colmap's database.db (image ids, for triangulating known poses)
  libsqlite3-dev
  # network: LibTorch (CPU; oneDNN for the 3D convolutions)
  libtorch-dev
  # evaluation and fusion: k-d trees, outlier removal, voxel grids
  libpcl-dev
  # the report's 3D viewer: three.js from the npm registry, pinned (pipelines/pipeline/viewer/package-lock.json)
  nodejs
)
TEST_PACKAGES=(
  # tests
  libgtest-dev libgmock-dev
  # benchmarks: peak memory of the programs they compare (GNU time)
  time
  # pipeline report test: loads report.html in headless Chromium
  chromium
  # scripts/fuzz.sh: clang with libFuzzer and the sanitizer runtimes (-fsanitize=fuzzer,address,undefined), and
  # llvm-symbolizer for readable stacks in sanitizer reports
  clang libclang-rt-14-dev llvm
  # pipeline slurm_test: a one-node Slurm cluster (munged, slurmctld, slurmd) for mvs2-pipeline --executor slurm
  slurm-wlm munge
)
case "${1:-}" in
  "") PACKAGES+=("${TEST_PACKAGES[@]}") ;;
  --no-tests) ;;
  *) echo "install_deps: unknown argument '$1' (none or --no-tests)" >&2; exit 2 ;;
esac

missing=()
for pkg in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$pkg")
  fi
done
# npm comes with some builds of nodejs (NodeSource's) and as Debian's own package with Debian's nodejs.
command -v npm >/dev/null || missing+=(npm)

if [ ${#missing[@]} -gt 0 ]; then
  SUDO=""
  if [ "$(id -u)" -ne 0 ]; then
    command -v sudo >/dev/null || { echo "install_deps: need root or sudo to install: ${missing[*]}" >&2; exit 1; }
    SUDO="sudo"
  fi
  echo "install_deps: installing ${missing[*]}"
  export DEBIAN_FRONTEND=noninteractive
  $SUDO apt-get update -qq
  $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
  echo "install_deps: done"
fi

# three.js for the report viewer, exactly as package-lock.json pins it (the build inlines it into the binary).
viewer="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)/pipelines/pipeline/viewer"
pinned="$(sed -n '/"node_modules\/three"/,/}/s/.*"version": "\([^"]*\)".*/\1/p' "$viewer/package-lock.json")"
installed="$(sed -n 's/^  "version": "\([^"]*\)".*/\1/p' "$viewer/node_modules/three/package.json" 2>/dev/null || true)"
if [ "$installed" != "$pinned" ]; then
  echo "install_deps: npm ci in $viewer (three.js $pinned)"
  (cd "$viewer" && npm ci --no-audit --no-fund --loglevel=error >/dev/null)
fi
