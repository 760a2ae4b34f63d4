#!/usr/bin/env bash
# Self-supervised adaptation on real photos (issue 7, part 5): `mvs2-pipeline --adapt_iters K` on the
# Middlebury scenes of ../shared/data with their exact cameras (no SfM, so that only K changes), for several K.
# No real scene has ground-truth depth (Middlebury withholds it), so what is reported is what a user sees: the
# fused points, the fraction of them inside the published bounding box, and the time adaptation costs. The
# synthetic counterpart, with depth errors against ground truth, is in docs/BENCHMARKS.md, "Depth".
#
# Usage:
#   bench/run_adaptation_bench.sh [--docs docs/BENCHMARKS.md] [--iters "0 20 50"] [--scenes "temple dino"]
# Environment:
#   MVS2_BUILD_DIR   build folder with pipelines/mvs2-pipeline and bench/scene_tools (default build/)
#   MVS2_BENCH_WORK  scratch folder (default $MVS2_BUILD_DIR/adaptation_bench); a rerun reuses the runs that
#                    finished (their logs) and resumes the others, so delete it to time everything again
#   MVS2_DATA        the shared data (default ../shared/data beside the checkout)
#   MVS2_THREADS     threads (default 2)
# About 2 minutes per scene and K = 20 on 2 cores; absent scenes are skipped with a message.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck source=bench/lib.sh
source "$root/bench/lib.sh"
build="${MVS2_BUILD_DIR:-$root/build}"
work="${MVS2_BENCH_WORK:-$build/adaptation_bench}"
data="${MVS2_DATA:-$root/../shared/data}"
threads="${MVS2_THREADS:-2}"
docs=""
iters="0 20 50"
scenes="temple dino"
while [ $# -gt 0 ]; do
  case "$1" in
    --docs) docs="$2"; shift 2 ;;
    --iters) iters="$2"; shift 2 ;;
    --scenes) scenes="$2"; shift 2 ;;
    *) echo "run_adaptation_bench: unknown argument '$1'" >&2; exit 2 ;;
  esac
done
pipeline="$build/pipelines/mvs2-pipeline"
tools="$build/bench/scene_tools"
for exe in "$pipeline" "$tools"; do
  [ -x "$exe" ] || { echo "run_adaptation_bench: $exe not found: build mvs2-pipeline and scene_tools (MVS2_BUILD_DIR)" >&2; exit 1; }
done
for k in $iters; do
  [[ "$k" =~ ^[0-9]+$ ]] || { echo "run_adaptation_bench: --iters takes non-negative integers, got '$k'" >&2; exit 2; }
done
mkdir -p "$work"
machine="$(machine_description)"
when="$(date -u '+%Y-%m-%d %H:%M UTC')"

rows=()
for scene in $scenes; do
  middlebury_scene "$scene" "$data" ||
    { echo "run_adaptation_bench: unknown scene '$scene' (temple, dino)" >&2; exit 2; }
  dir="$scene_dir" par="$scene_par" bbox="$scene_bbox"
  if [ ! -d "$dir" ]; then
    echo "run_adaptation_bench: $dir not found, skipping $scene (the shared data is not on this machine)"
    continue
  fi
  cameras="$work/${scene}_cameras"
  "$tools" middlebury_model "$dir/$par" 640 480 "$cameras"
  for k in $iters; do
    out="$work/${scene}_k$k"
    log="$out.log"
    if [ -f "$out/fused.ply" ] && grep -q -E '^  total: ' "$log" 2>/dev/null; then
      # Done by an earlier run: its log has the times (a rerun of the pipeline would only skip every stage).
      echo "run_adaptation_bench: $scene, K = $k: done earlier ($log)"
    else
      echo "run_adaptation_bench: $scene, K = $k: mvs2-pipeline $dir $out --sparse $cameras --adapt_iters $k"
      if ! "$pipeline" "$dir" "$out" --sparse "$cameras" --threads "$threads" --adapt_iters "$k" > "$log" 2>&1; then
        cat "$log"
        echo "run_adaptation_bench: $scene with K = $k failed (log $log)" >&2
        exit 1
      fi
    fi
    points="$(grep -m1 -E '^  points: +' "$log" | awk '{print $2}')"
    # shellcheck disable=SC2086
    inside="$("$tools" bbox_fraction "$out/fused.ply" $bbox | awk '{printf "%.1f%%", 100 * $6}')"
    adapt="-"
    if [ "$k" -gt 0 ]; then
      # "adapted in 27.3 s, loss ..." or "adapted in 1 min 13 s, loss ..."
      adapt="$(grep -m1 -E 'adapted in .*, loss' "$log" | sed -E 's/.*adapted in (.*), loss.*/\1/' || true)"
      # A pipeline resumed after its depth stage prints no adaptation line.
      [ -n "$adapt" ] || adapt="(not in the log)"
    fi
    rows+=("| $scene | $k | $adapt | $(stage_time "$log" depth) | $points | $inside |")
  done
done

section="$(
  echo "## Adaptation on real scenes"
  echo
  echo "\`mvs2-pipeline --adapt_iters K\` (\`bench/run_adaptation_bench.sh\`): the Middlebury photos with their exact"
  echo "cameras as \`--sparse\` (no SfM, so only K changes), default preset, default weights; each K adapts a fresh"
  echo "copy of the weights on the scene's own views (160x128 crops, no ground truth) before predicting. Middlebury"
  echo "withholds the ground truth, so the table shows the fused points and the fraction of them inside the"
  echo "published bounding box; depth errors against ground truth for K are in \"Depth\" (synthetic scenes). The"
  echo "depth stage includes the adaptation. Machine: $machine; $threads thread(s); date $when;"
  echo "command \`MVS2_THREADS=$threads bench/run_adaptation_bench.sh${docs:+ --docs $docs} --iters \"$iters\"\`."
  echo
  echo "| scene | K | adaptation | depth stage | points | in box |"
  echo "|---|---|---|---|---|---|"
  printf '%s\n' "${rows[@]}"
)"
echo
echo "$section"
if [ -n "$docs" ]; then
  replace_docs_section "$docs" "## Adaptation on real scenes" "$section"
  echo "run_adaptation_bench: wrote the section to $docs"
fi
