#!/usr/bin/env bash
# The unit tests that do not link LibTorch, built with AddressSanitizer and UndefinedBehaviorSanitizer (gcc) in
# build-asan/ and run there: any report fails the test that caused it.
#   scripts/sanitize.sh [extra ctest arguments]
# Suites: core_test, colmap_plugin_test, image_codecs_test, fusion_test, layering_test, fuzz_regression_test.
# The LibTorch tests (network/, pipelines/) are left out: LibTorch is not built with ASan and its start-up alone
# reports leaks and container overflows of its own.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${MVS2_ASAN_BUILD_DIR:-$root/build-asan}"
export CCACHE_BASEDIR="$root" CCACHE_NOHASHDIR=1

# folder of the build tree (ctest --test-dir) -> test executables built there
suites=(core:core_test colmap_plugin:colmap_plugin_test colmap_plugin:image_codecs_test fusion:fusion_test
        tests:layering_test tests/fuzz:fuzz_regression_test)

if [ ! -f "$build/CMakeCache.txt" ]; then
  cmake -S "$root" -B "$build" -DCMAKE_BUILD_TYPE=RelWithDebInfo \
    -DCMAKE_CXX_FLAGS="-fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer" \
    -DCMAKE_EXE_LINKER_FLAGS="-fsanitize=address,undefined" >/dev/null
fi
targets=()
dirs=()
for suite in "${suites[@]}"; do
  targets+=("${suite#*:}")
  case " ${dirs[*]} " in *" ${suite%%:*} "*) ;; *) dirs+=("${suite%%:*}") ;; esac
done
cmake --build "$build" -j "$(nproc)" --target "${targets[@]}"

# Leaks are reports too (detect_leaks); UB stops the test (-fno-sanitize-recover=all above).
export ASAN_OPTIONS="halt_on_error=1:detect_leaks=1:strict_string_checks=1:detect_stack_use_after_return=1"
export UBSAN_OPTIONS="halt_on_error=1:print_stacktrace=1"
status=0
for dir in "${dirs[@]}"; do
  ctest --test-dir "$build/$dir" --output-on-failure -j "$(nproc)" "$@" || status=1
done
exit $status
