#!/usr/bin/env bash
# Builds the libFuzzer targets of tests/fuzz with clang, ASan and UBSan in build-fuzz/, writes their seed
# corpora with the project's own writers, and runs every target for a fixed number of executions on the seeds
# and the committed crash inputs (tests/fuzz/regressions/TARGET). Exits non-zero on any crash, hang, leak,
# out-of-memory, oversized allocation or UB report; the input that caused it is left in
# build-fuzz/artifacts/TARGET/. Prints executions, time and new coverage per target.
#   scripts/fuzz.sh [--runs N] [TARGET...]      N executions per target (default 30000: about 3 min in all on
#                                               2 cores); targets: all of `make_seeds --list` when none given
# MVS2_FUZZ_SEED sets libFuzzer's -seed (default 1, so that CI runs are reproducible); 0 means random.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${MVS2_FUZZ_BUILD_DIR:-$root/build-fuzz}"
runs=30000
targets=()
while [ $# -gt 0 ]; do
  case "$1" in
    --runs) runs="${2:?--runs needs a number}"; shift 2 ;;
    --runs=*) runs="${1#--runs=}"; shift ;;
    -h|--help) sed -n '2,10p' "$0"; exit 0 ;;
    -*) echo "fuzz.sh: unknown option '$1'" >&2; exit 2 ;;
    *) targets+=("$1"); shift ;;
  esac
done
[[ "$runs" =~ ^[0-9]+$ ]] || { echo "fuzz.sh: --runs must be a number, got '$runs'" >&2; exit 2; }
export CCACHE_BASEDIR="$root" CCACHE_NOHASHDIR=1

command -v clang++ >/dev/null || { echo "fuzz.sh: clang++ is missing (scripts/install_deps.sh installs it)" >&2; exit 1; }
if [ ! -f "$build/CMakeCache.txt" ]; then
  CC=clang CXX=clang++ cmake -S "$root" -B "$build" -DMVS2_FUZZ=ON -DCMAKE_BUILD_TYPE=RelWithDebInfo >/dev/null
fi
cmake --build "$build" -j "$(nproc)" >"$build/build.log" 2>&1 || { tail -40 "$build/build.log"; exit 1; }
bin="$build/tests/fuzz"

mapfile -t listing < <("$bin/make_seeds" --list)
if [ ${#targets[@]} -eq 0 ]; then
  for line in "${listing[@]}"; do targets+=("${line%% *}"); done
fi

# Inputs are written to files under a scratch folder of this run (in memory where /dev/shm exists).
scratch="$(mktemp -d "$( [ -d /dev/shm ] && echo /dev/shm || echo "${TMPDIR:-/tmp}")/mvs2-fuzz.XXXXXX")"
trap 'rm -rf "$scratch"' EXIT
export TMPDIR="$scratch"
rm -rf "$build/seeds" "$build/corpus"
"$bin/make_seeds" "$build/seeds" >/dev/null

# halt at the first report; leaks are reports too. -fno-sanitize-recover=all makes UB fatal at compile time.
export ASAN_OPTIONS="halt_on_error=1:detect_leaks=1:abort_on_error=0:symbolize=1"
export UBSAN_OPTIONS="halt_on_error=1:print_stacktrace=1"
seed="${MVS2_FUZZ_SEED:-1}"

printf '%-18s %9s %7s %9s %9s %8s\n' target executions seconds cov_start cov_end corpus
failed=()
total_start=$(date +%s%N)
for target in "${targets[@]}"; do
  max_len=""
  for line in "${listing[@]}"; do
    read -r name len _ <<<"$line"
    [ "$name" = "$target" ] && max_len="$len"
  done
  [ -n "$max_len" ] || { echo "fuzz.sh: no target '$target' (make_seeds --list names them)" >&2; exit 2; }
  corpus="$build/corpus/$target"
  artifacts="$build/artifacts/$target"
  log="$build/logs/$target.log"
  mkdir -p "$corpus" "$artifacts" "$(dirname "$log")"
  inputs=("$corpus" "$build/seeds/$target")
  [ -d "$root/tests/fuzz/regressions/$target" ] && inputs+=("$root/tests/fuzz/regressions/$target")
  # -malloc_limit_mb: no reader may ask for 64 MB at once for an input of a few KB (a count or a size from a
  # header trusted before the file's size backs it); -timeout: seconds per input, a hang otherwise.
  start=$(date +%s%N)
  rc=0
  "$bin/fuzz_$target" -runs="$runs" -seed="$seed" -max_len="$max_len" -timeout=10 -rss_limit_mb=2048 \
    -malloc_limit_mb=64 -print_final_stats=1 -artifact_prefix="$artifacts/" "${inputs[@]}" >"$log" 2>&1 || rc=$?
  seconds=$(( ($(date +%s%N) - start) / 1000000 ))
  execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log" | tail -1)
  cov_start=$(sed -n 's/.*INITED cov: \([0-9]*\).*/\1/p' "$log" | tail -1)
  # (|| true: a target that dies before its first status line has none, and the report below must still run)
  cov_end=$(grep -E '^#[0-9]+' "$log" | sed -n 's/.* cov: \([0-9]*\).*/\1/p' | tail -1 || true)
  corp=$(grep -E '^#[0-9]+' "$log" | sed -n 's/.* corp: \([0-9]*\).*/\1/p' | tail -1 || true)
  printf '%-18s %9s %5d.%d %9s %9s %8s\n' "$target" "${execs:-?}" $((seconds / 1000)) $((seconds % 1000 / 100)) "${cov_start:-?}" "${cov_end:-?}" "${corp:-?}"
  if [ "$rc" -ne 0 ] || grep -qE 'ERROR: (AddressSanitizer|LeakSanitizer|libFuzzer)|runtime error:|SUMMARY: ' "$log"; then
    failed+=("$target")
    echo "---- fuzz_$target failed (exit $rc); log $log; input(s) in $artifacts/:"
    grep -nE 'ERROR:|runtime error:|SUMMARY:|uncaught|Test unit written' "$log" | head -20 || true
    grep -E '^ +#[0-9]+ ' "$log" | head -15 || true
    echo "---- reproduce: $bin/fuzz_$target ARTIFACT; once fixed, commit it to tests/fuzz/regressions/$target/"
  fi
done
printf 'fuzz.sh: %d target(s), %s executions each, %d s\n' "${#targets[@]}" "$runs" \
  $(( ($(date +%s%N) - total_start) / 1000000000 ))
if [ ${#failed[@]} -gt 0 ]; then
  echo "fuzz.sh: FAILED: ${failed[*]}" >&2
  exit 1
fi
