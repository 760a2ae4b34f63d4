#!/usr/bin/env bash
# Installs dependencies, configures and builds (incrementally when build/ exists; through ccache when present),
# then runs every test, then the torch-free unit tests under ASan+UBSan (scripts/sanitize.sh, build-asan/) and
# the fuzz targets for a fixed number of executions (scripts/fuzz.sh, build-fuzz/; docs/RELIABILITY.md).
# Usage: scripts/test.sh [extra ctest arguments]   (they apply to the normal tests only)
# MVS2_SKIP_SANITIZERS=1 stops after the normal tests.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${MVS2_BUILD_DIR:-$root/build}"
jobs="$(nproc)"
# ccache keys on relative paths below the project, so a fresh clone elsewhere (CI) reuses earlier builds.
export CCACHE_BASEDIR="$root" CCACHE_NOHASHDIR=1

"$root/scripts/install_deps.sh"

if [ ! -f "$build/CMakeCache.txt" ]; then
  cmake -S "$root" -B "$build" -DCMAKE_BUILD_TYPE=Release >/dev/null
fi
cmake --build "$build" -j "$jobs"
# The browser test of the report viewer fails here, instead of skipping, when Chromium or Node.js is missing.
export MVS2_REQUIRE_BROWSER=1
# soak_test mounts small and read-only tmpfs folders (root): here a missing permission fails instead of skipping.
export MVS2_REQUIRE_MOUNTS=1
# slurm_test starts a one-node Slurm cluster (slurm-wlm, munge): here one that does not start fails instead of skipping.
export MVS2_REQUIRE_SLURM=1
ctest --test-dir "$build" --output-on-failure -j "$jobs" "$@"
echo "test.sh: build and tests in $SECONDS s"
[ "${MVS2_SKIP_SANITIZERS:-0}" = 1 ] && exit 0
start=$SECONDS
"$root/scripts/sanitize.sh"
echo "test.sh: sanitizer build and tests in $((SECONDS - start)) s"
start=$SECONDS
"$root/scripts/fuzz.sh"
echo "test.sh: fuzzing in $((SECONDS - start)) s; all in $SECONDS s"
