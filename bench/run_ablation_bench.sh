#!/usr/bin/env bash
# The ablations of the paper's Tables 2 and 3 (issue 7): trains each variant with the recipe of the shipped
# weights (scripts/train_default.sh: same data, crops, D, seed, learning rate and schedule, for the same number
# of iterations), changing one thing only, then scores them all beside the full model trained the same way
# (models/ablations/full.pt: the shipped weights as they were at 2519 iterations) on
# the held-out scenes of bench/run_depth_bench.sh, into docs/BENCHMARKS.md's "Ablations" section with --docs.
#
#   no_spn          Table 2 (a): no SPN refinement (--spn_iterations 0); the loss is on the upsampled coarse depth
#   variance_only   Table 2 (b): cost volume of the variance alone, as MVSNet (--reference_features 0)
#   no_consistency  Table 2 (c): view synthesis only (--loss no_consistency: no L_m, L_d, L_b)
#   bc_only         Table 3 (a): consistency through multi-view brightness consistency only (--loss bc_only)
#   cc_only         Table 3 (b): consistency through cross-view image and depth consistency only (--loss cc_only)
#
# Every training is resumable (models/ablations/NAME.pt.state; rerun this script to continue) and a finished one
# is not trained again. On this project's 2-core VM one variant takes about 55 minutes with 1 thread, and two
# 1-thread runs side by side are each as fast as one 2-thread run, so the default runs two at a time.
#
# Usage:
#   bench/run_ablation_bench.sh [--train-only] [extra depth_bench flags, e.g. --docs docs/BENCHMARKS.md]
# Environment:
#   MVS2_BUILD_DIR        build folder with pipelines/mvs2 and bench/depth_bench (default build/)
#   MVS2_ABLATIONS        the variants to train and score, comma separated (default: all five above)
#   MVS2_ABLATION_ITERS   iterations of each variant (default 2519, where the shipped weights stopped)
#   MVS2_ABLATION_JOBS    variants trained at once, 1 thread each (default 2)
#   MVS2_ABLATION_OUT     where the variants' checkpoints go (default models/ablations); their reports go to
#                         MVS2_ABLATION_REPORTS (default docs/training/ablations)
#   MVS2_FULL_WEIGHTS     the "full" row (default models/ablations/full.pt, trained by the same recipe)
#   MVS2_ABLATION_DEPTHS  planes D of the scoring (default 96, the default preset); MVS2_ABLATION_SOURCES (2)
#   and those of scripts/train_default.sh (MVS2_TRAIN_DATA, MVS2_SHARED_DATA, MVS2_DEVICE, ...) and of
#   bench/run_depth_bench.sh (MVS2_BENCH_WORK, MVS2_BENCH_SCENES, ...).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
data="${MVS2_TRAIN_DATA:-$root/train_data}"
variants="${MVS2_ABLATIONS:-no_spn,variance_only,no_consistency,bc_only,cc_only}"
iters="${MVS2_ABLATION_ITERS:-2519}"
jobs="${MVS2_ABLATION_JOBS:-2}"
full="${MVS2_FULL_WEIGHTS:-models/ablations/full.pt}"
out_dir="${MVS2_ABLATION_OUT:-models/ablations}"
report_dir="${MVS2_ABLATION_REPORTS:-docs/training/ablations}"
depths="${MVS2_ABLATION_DEPTHS:-96}"
sources="${MVS2_ABLATION_SOURCES:-2}"
train_only=0
if [ "${1:-}" = "--train-only" ]; then train_only=1; shift; fi
[[ "$jobs" =~ ^[1-9][0-9]*$ ]] || { echo "run_ablation_bench: MVS2_ABLATION_JOBS must be a positive integer, got '$jobs'" >&2; exit 1; }
[[ "$iters" =~ ^[1-9][0-9]*$ ]] || { echo "run_ablation_bench: MVS2_ABLATION_ITERS must be a positive integer, got '$iters'" >&2; exit 1; }

# name -> "loss|extra mvs2 train flags"
declare -A recipe=(
  [no_spn]="full|--spn_iterations 0"
  [variance_only]="full|--reference_features 0"
  [no_consistency]="no_consistency|"
  [bc_only]="bc_only|"
  [cc_only]="cc_only|"
)
declare -A label=(
  [no_spn]="(a) w/o SPN refinement"
  [variance_only]="(b) variance-only cost volume"
  [no_consistency]="(c) w/o view consistency loss"
  [bc_only]="BC only (Table 3 (a))"
  [cc_only]="CC only (Table 3 (b))"
)
IFS=',' read -r -a names <<<"$variants"
for name in "${names[@]}"; do
  [ -n "${recipe[$name]+x}" ] || { echo "run_ablation_bench: unknown variant '$name' (known: ${!recipe[*]})" >&2; exit 1; }
done

# Trained: its report says it finished all the iterations asked for now.
finished() {
  grep -q '^| status | finished |' "$report_dir/$1.md" 2>/dev/null &&
    grep -q "^| iterations | $iters of $iters |" "$report_dir/$1.md"
}

train() {  # name
  local name="$1" loss="${recipe[$1]%%|*}" flags="${recipe[$1]#*|}"
  echo "run_ablation_bench: training $name ($(date -u)); log $data/$name.log"
  # shellcheck disable=SC2086
  MVS2_TRAIN_OUT="$out_dir/$name.pt" MVS2_TRAIN_REPORT="$report_dir/$name.md" \
    MVS2_TRAIN_LOSS="$loss" MVS2_TRAIN_ITERS="$iters" MVS2_THREADS=1 \
    scripts/train_default.sh --lr 4e-4 $flags >>"$data/$name.log" 2>&1
}

mkdir -p "$out_dir" "$report_dir" "$data"
running=0
for name in "${names[@]}"; do
  if finished "$name"; then echo "run_ablation_bench: $name is trained"; continue; fi
  if [ "$running" -ge "$jobs" ]; then wait -n; running=$((running - 1)); fi
  train "$name" &
  running=$((running + 1))
done
status=0
while [ "$running" -gt 0 ]; do
  wait -n || status=$?
  running=$((running - 1))
done
for name in "${names[@]}"; do
  finished "$name" || { echo "run_ablation_bench: $name did not finish (see $data/$name.log); rerun to resume" >&2; exit 1; }
done
[ "$status" = 0 ] || exit "$status"
[ "$train_only" = 0 ] || exit 0

args=(--ablation "(d) full MVS2=$full")
for name in "${names[@]}"; do args+=(--ablation "${label[$name]}=$out_dir/$name.pt"); done
full_note="\`$full\`"
[ "$full" != models/ablations/full.pt ] || full_note="\`$full\`, the shipped weights as they were after 2519 iterations \
of the same recipe (2 threads; report \`docs/training/ablations/full.md\`)"
note="Each variant is trained from scratch by \`scripts/train_default.sh\` (the recipe of the shipped weights: \
same data, crops, D = 48, seed, learning rate 4e-4 and schedule) for $iters iterations with 1 thread, changing \
one thing only; the full row is $full_note. One seed each, so small differences may be noise (a second seed \
of every variant would double the cost; not measured). Training reports: \`$report_dir/\`."
# Validation during training (the recipe's two validation scenes, other seeds than the scoring's): Abs Rel at
# iterations 1000 and 2000 of each training report.
full_report="docs/training/$(basename "$full" .pt).md"  # mvs2 train's default report
[ "$full" != models/ablations/full.pt ] || full_report=docs/training/ablations/full.md
val_at() {  # report iteration
  local value
  value="$(grep -E "^\| $2 \| [0-9.]+ \|" "$1" 2>/dev/null | head -n 1 | cut -d'|' -f3 | tr -d ' ')"
  echo "${value:--}"
}
val_table="| variant | validation Abs Rel at 1000 | at 2000 |"$'\n'"|---|---|---|"
val_table+=$'\n'"| (d) full MVS2 | $(val_at "$full_report" 1000) | $(val_at "$full_report" 2000) |"
for name in "${names[@]}"; do
  report="$report_dir/$name.md"
  val_table+=$'\n'"| ${label[$name]} | $(val_at "$report" 1000) | $(val_at "$report" 2000) |"
done
note+=$'\n\n'"Validation during training (\`mvs2 train --val_workspace\`: the recipe's two validation scenes, \
pooled, D = 48, from the training reports):"$'\n\n'"$val_table"
command="bench/run_ablation_bench.sh${*:+ $*}"
[ "$variants" = "no_spn,variance_only,no_consistency,bc_only,cc_only" ] || command="MVS2_ABLATIONS=$variants $command"
[ "$iters" = 2519 ] || command="MVS2_ABLATION_ITERS=$iters $command"
MVS2_BENCH_COMMAND="$command" MVS2_BENCH_ADAPT="" exec bench/run_depth_bench.sh "${args[@]}" \
  --num_depths "$depths" --sources "$sources" --ablation_note "$note" "$@"
