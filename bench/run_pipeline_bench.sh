#!/usr/bin/env bash
# The pipeline benchmark of issue 8: `mvs2-pipeline` on the real scenes of ../shared/data from their raw photos
# (real SfM: templeSparseRing, dinoSparseRing, sceaux_castle), with time per stage, peak memory, points, the
# fraction of points inside the published bounding box (Middlebury: the result is moved into the exact
# cameras' frame with --align_to) and the report's two previews; then a synthetic scene with ground truth at
# each quality preset (fast, default, high), scored by `mvs2 eval cloud`.
#
# Usage:
#   bench/run_pipeline_bench.sh [--docs docs/BENCHMARKS.md] [--only real|synth]
#                               [--scenes "temple dino sceaux temple_exact dino_exact"]
# (NAME_exact: the Middlebury photos with their exact cameras as --sparse, no SfM: the model has no 3D points,
# so the pipeline triangulates them with the poses held.)
# Environment:
#   MVS2_BUILD_DIR   build folder with pipelines/mvs2, pipelines/mvs2-pipeline, bench/scene_tools (default build/)
#   MVS2_BENCH_WORK  scratch folder (default $MVS2_BUILD_DIR/pipeline_bench); reruns resume (the pipeline's own
#                    stage records), so delete it to time everything again
#   MVS2_DATA        the shared data (default ../shared/data beside the checkout)
#   MVS2_THREADS     threads (default 2)
# The scenes that are absent are skipped with a message. About 10-15 minutes on 2 quiet cores.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck source=bench/lib.sh
source "$root/bench/lib.sh"
build="${MVS2_BUILD_DIR:-$root/build}"
work="${MVS2_BENCH_WORK:-$build/pipeline_bench}"
data="${MVS2_DATA:-$root/../shared/data}"
threads="${MVS2_THREADS:-2}"
docs=""
only=""
scenes="temple dino sceaux temple_exact dino_exact"
while [ $# -gt 0 ]; do
  case "$1" in
    --docs) docs="$2"; shift 2 ;;
    --only) only="$2"; shift 2 ;;
    --scenes) scenes="$2"; shift 2 ;;
    *) echo "run_pipeline_bench: unknown argument '$1'" >&2; exit 2 ;;
  esac
done
pipeline="$build/pipelines/mvs2-pipeline"
mvs2="$build/pipelines/mvs2"
tools="$build/bench/scene_tools"
for exe in "$pipeline" "$mvs2" "$tools"; do
  [ -x "$exe" ] || { echo "run_pipeline_bench: $exe not found: build mvs2, mvs2-pipeline and scene_tools (MVS2_BUILD_DIR)" >&2; exit 1; }
done
mkdir -p "$work"
machine="$(machine_description)"
today="$(date +%Y-%m-%d)"

# Seconds of a stage_time (bench/lib.sh).
to_seconds() {
  awk '{ s = 0; for (i = 1; i < NF; i++) { if ($(i+1) == "h") s += 3600 * $i; else if ($(i+1) == "min") s += 60 * $i;
         else if ($(i+1) == "s") s += $i } printf "%.1f", s }' <<< "$1"
}
summary_field() {  # LOG REGEX -> the rest of the matching summary line
  grep -m1 -E "$2" "$1" | sed -E "s/$2//"
}
# The two previews of OUT/report.html as PNG files.
extract_previews() {  # REPORT PREFIX
  local k
  for k in 0 1; do
    grep -o "class=\"preview preview$k\"[^>]*" "$1" | sed -E 's/.*base64,([^"]*)".*/\1/' | base64 -d > "$2_preview$k.png"
  done
}

real_rows=()
if [ "$only" != "synth" ]; then
  for scene in $scenes; do
    if [ "$scene" = sceaux ]; then
      dir="$data/sceaux_castle/images" par="" bbox=""
    elif middlebury_scene "${scene%_exact}" "$data"; then
      dir="$scene_dir" par="$scene_par" bbox="$scene_bbox"
    else
      echo "run_pipeline_bench: unknown scene '$scene' (temple, dino, sceaux, temple_exact, dino_exact)" >&2; exit 2
    fi
    if [ ! -d "$dir" ]; then
      echo "run_pipeline_bench: $dir not found, skipping $scene (the shared data is not on this machine)"
      continue
    fi
    out="$work/$scene"
    args=(--threads "$threads")
    if [ -n "$par" ]; then
      exact="$work/${scene%_exact}_cameras"
      "$tools" middlebury_model "$dir/$par" 640 480 "$exact"
      case "$scene" in
        *_exact) args+=(--sparse "$exact") ;;
        *) args+=(--align_to "$exact") ;;
      esac
    fi
    echo "run_pipeline_bench: $scene: mvs2-pipeline $dir $out ${args[*]}"
    log="$work/$scene.log"
    if ! "$pipeline" "$dir" "$out" "${args[@]}" > "$log" 2>&1; then
      cat "$log"
      error="$(grep -m1 '^error: ' "$log" | sed -E 's/^error: mvs2-pipeline: [^ ]+ //; s/ \(log: [^)]*\)//; s/\|/\\|/g' |
        sed "s#$data#shared/data#g")"
      real_rows+=("| $scene | failed: ${error:0:300} | | | | | | | | |")
      continue
    fi
    cat "$log"
    images="$(summary_field "$log" '^  images: +')"
    points="$(summary_field "$log" '^  points: +' | awk '{print $1}')"
    total="$(summary_field "$log" '^  total: +')"
    inside="-"
    if [ -n "$bbox" ]; then
      # shellcheck disable=SC2086
      inside="$("$tools" bbox_fraction "$out/fused.ply" $bbox | awk '{printf "%.1f%%", 100 * $6}')"
    fi
    sum=0
    for stage in check sfm undistort align depth fusion report; do
      sum="$(awk -v a="$sum" -v b="$(to_seconds "$(stage_time "$log" "$stage")")" 'BEGIN { printf "%.1f", a + b }')"
    done
    memory="$(sed -E 's/.*peak memory ([0-9.]+) GB \(mvs2-pipeline\), ([0-9.]+) GB.*/\1 GB \/ \2 GB/' <<< "$total")"
    sfm_time="$(stage_time "$log" sfm)"
    [ -n "$sfm_time" ] || sfm_time="$(stage_time "$log" undistort)"
    real_rows+=("| $scene | $images | $sfm_time | $(stage_time "$log" depth) | $(stage_time "$log" fusion) | $(stage_time "$log" report) | $sum s | $memory | $points | $inside |")
    # Previews only of the Middlebury scenes (free to show with credit); sceaux_castle's photos are for internal
    # use and are never redistributed, nor are renderings coloured from them.
    if [ -n "$docs" ] && [ "$scene" != sceaux ] && [ "$scene" != temple_exact ]; then
      mkdir -p "$root/docs/benchmarks"
      extract_previews "$out/report.html" "$root/docs/benchmarks/$scene"
    fi
  done
fi

synth_rows=()
if [ "$only" != "real" ]; then
  scene_dir="$work/synth_scene"
  [ -f "$scene_dir/scene.json" ] || "$mvs2" synth --out "$scene_dir"
  for quality in fast default high; do
    out="$work/synth_$quality"
    echo "run_pipeline_bench: synthetic scene, --quality $quality"
    "$pipeline" "$scene_dir/images" "$out" --quality "$quality" --sparse "$scene_dir/sparse" --threads "$threads" \
      2>&1 | tee "$work/synth_$quality.log"
    "$mvs2" eval cloud --gt "$scene_dir/gt/points.ply" --pred "$out/fused.ply" --bbox "$scene_dir/scene.json" \
      --json "$out/eval_cloud.json" > "$work/synth_$quality.eval.log"
    json="$out/eval_cloud.json"
    acc="$(grep -m1 '"accuracy"' "$json" | sed -E 's/.*"mean": ([0-9.e+-]+).*/\1/')"
    compl="$(grep -m1 '"completeness"' "$json" | sed -E 's/.*"mean": ([0-9.e+-]+).*/\1/')"
    scores="$(grep '"tau_fraction"' "$json" | sed -E 's/.*"precision": ([0-9.e+-]+), "recall": ([0-9.e+-]+), "fscore": ([0-9.e+-]+).*/\1 \2 \3/' |
      awk '{printf "%s%.2f / %.2f / %.2f", (NR > 1 ? " | " : ""), $1, $2, $3}')"
    log="$work/synth_$quality.log"
    points="$(summary_field "$log" '^  points: +' | awk '{print $1}')"
    synth_rows+=("| $quality | $(stage_time "$log" depth) | $(stage_time "$log" fusion) | $points | $(printf '%.4f' "$acc") | $(printf '%.4f' "$compl") | $scores |")
  done
fi

section="$(
  echo "## Pipeline: mvs2-pipeline on real and synthetic scenes"
  echo
  echo "Machine: $machine; date $today; command \`bench/run_pipeline_bench.sh${docs:+ --docs $docs}${only:+ --only $only}\` (MVS2_THREADS=$threads, default weights)."
  if [ ${#real_rows[@]} -gt 0 ]; then
    echo
    echo "Real photos, default preset. temple, dino, sceaux: the raw flow (colmap SfM on the photos); the Middlebury"
    echo "results are moved into the frame of the exact cameras (\`--align_to\`, a model written from \`*_par.txt\`)"
    echo "so that the published bounding box applies. NAME_exact: no SfM, the exact cameras given as \`--sparse\`"
    echo "(the model has no points: the pipeline triangulates them with the poses held). \"in box\" is the fraction"
    echo "of fused points inside the box (Middlebury withholds the ground truth itself). Stage times as the"
    echo "pipeline's summary prints them (sfm includes undistortion, and the triangulation for NAME_exact);"
    echo "total is their sum; peak memory of mvs2-pipeline itself / of the largest colmap step (getrusage)."
    echo
    echo "| scene | images | sfm | depth | fusion | report | total | peak memory | points | in box |"
    echo "|---|---|---|---|---|---|---|---|---|---|"
    printf '%s\n' "${real_rows[@]}"
    echo
    for scene in $scenes; do
      [ -f "$root/docs/benchmarks/${scene}_preview0.png" ] && [ -n "$docs" ] &&
        echo "![$scene, first preview](benchmarks/${scene}_preview0.png) ![$scene, second preview](benchmarks/${scene}_preview1.png)"
    done
    echo
    echo "Previews: the report's two point-splatting renderings of fused.ply (Middlebury data by Seitz, Curless,"
    echo "Diebel, Scharstein and Szeliski). sceaux_castle's are in its report.html only: its photos (Pierre Moulon,"
    echo "openMVG) are for internal use, so nothing coloured from them is committed."
  fi
  if [ ${#synth_rows[@]} -gt 0 ]; then
    echo
    echo "Synthetic scene (\`mvs2 synth\` defaults: 16 views at 640x480 on a ring) with its exact cameras"
    echo "(\`--sparse\`, so that the presets differ only in the dense stages), scored by \`mvs2 eval cloud\` inside the"
    echo "scene's evaluation box; accuracy and completeness are mean distances in scene units (box diagonal 4.9);"
    echo "each tau column is precision / recall / F-score at that fraction of the diagonal."
    echo
    echo "| preset | depth | fusion | points | accuracy | completeness | tau 0.2% | tau 0.5% | tau 1% | tau 2% |"
    echo "|---|---|---|---|---|---|---|---|---|---|"
    printf '%s\n' "${synth_rows[@]}"
  fi
)"
echo
echo "$section"
if [ -n "$docs" ]; then
  replace_docs_section "$docs" "## Pipeline: mvs2-pipeline on real and synthetic scenes" "$section"
  echo "run_pipeline_bench: wrote the section to $docs"
fi
