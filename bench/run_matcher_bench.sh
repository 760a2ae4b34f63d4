#!/usr/bin/env bash
# The matcher benchmark of issue 19: `mvs2 sfm` (colmap 3.8 on CPU through colmap_plugin's RunSfm) on one rendered
# scene of many views with each matcher, against exhaustive matching in the same run: image pairs matched and
# verified, time of matching (the vocabulary tree's building included) and of the whole SfM, images registered,
# and the registered cameras' error against the exact ones after a similarity alignment.
#
# Usage:
#   bench/run_matcher_bench.sh [--docs docs/BENCHMARKS.md] [--views 200] [--matchers "exhaustive auto auto_gps sequential"]
# Matchers: exhaustive; auto (PNG photos, no GPS: what the pipeline picks above SfmOptions::exhaustive_max_images,
# the vocabulary tree built from the scene's features); auto_gps (the same photos as JPEG with their exact camera
# centres as EXIF GPS, 1 scene unit = 10 m: auto picks the spatial matcher); vocab_tree, spatial and sequential
# by name (sequential in file order, which on the hemisphere's golden-angle spiral is not a path).
# Environment:
#   MVS2_BUILD_DIR        build folder with pipelines/mvs2 and bench/scene_tools (default build/)
#   MVS2_BENCH_WORK       scratch folder (default $MVS2_BUILD_DIR/matcher_bench); the rendered scene is reused
#                         when it was rendered with the same options, every SfM runs again
#   MVS2_THREADS          threads (default 2)
#   MVS2_BENCH_FEATURES   SIFT features per image (default 1024, to keep exhaustive matching of 200 views
#                         within half an hour on 2 cores; the product's default is 8192)
# About 40 minutes on 2 cores for 200 views.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck source=bench/lib.sh
source "$root/bench/lib.sh"
build="${MVS2_BUILD_DIR:-$root/build}"
work="${MVS2_BENCH_WORK:-$build/matcher_bench}"
threads="${MVS2_THREADS:-2}"
features="${MVS2_BENCH_FEATURES:-1024}"
docs=""
views=200
matchers="exhaustive auto auto_gps sequential"
while [ $# -gt 0 ]; do
  case "$1" in
    --docs) docs="$2"; shift 2 ;;
    --views) views="$2"; shift 2 ;;
    --matchers) matchers="$2"; shift 2 ;;
    *) echo "run_matcher_bench: unknown argument '$1'" >&2; exit 2 ;;
  esac
done
mvs2="$build/pipelines/mvs2"
tools="$build/bench/scene_tools"
for exe in "$mvs2" "$tools"; do
  [ -x "$exe" ] || { echo "run_matcher_bench: $exe not found: build mvs2 and scene_tools (MVS2_BUILD_DIR)" >&2; exit 1; }
done
case " $matchers " in *" exhaustive "*) ;; *) echo "run_matcher_bench: --matchers must include exhaustive (the baseline)" >&2; exit 2 ;; esac
mkdir -p "$work"
machine="$(machine_description)"
today="$(date +%Y-%m-%d)"
load_start="$(cut -d' ' -f1-3 /proc/loadavg)"

scene="$work/scene"
synth_args=(--scene objects --path hemisphere --views "$views" --width 480 --height 360 --supersample 2
            --gt_points 100000 --occlusion_neighbors 0 --num_threads "$threads")
if [ "$(cat "$scene/synth_args" 2>/dev/null)" != "${synth_args[*]}" ]; then
  rm -rf "$scene"
  echo "run_matcher_bench: rendering $views views"
  "$mvs2" synth --out "$scene.tmp" "${synth_args[@]}" --quiet
  printf '%s' "${synth_args[*]}" > "$scene.tmp/synth_args"
  mv "$scene.tmp" "$scene"
fi
if [[ " $matchers " == *" auto_gps "* || " $matchers " == *" spatial "* ]] && [ ! -f "$scene/gps_images.done" ]; then
  rm -rf "$scene/gps_images"
  "$tools" gps_images "$scene/sparse" "$scene/images" "$scene/gps_images" 10
  touch "$scene/gps_images.done"
fi

# One SfM run: NAME MATCHER IMAGES; leaves $work/runs/NAME/out.txt.
run_sfm() {
  local name="$1" matcher="$2" images="$3" dir="$work/runs/$1"
  rm -rf "$dir"
  mkdir -p "$dir"
  echo "run_matcher_bench: $name (--SfM.matcher $matcher)"
  local start end
  start=$(date +%s.%N)
  "$mvs2" sfm --image_path "$images" --workspace_path "$dir/ws" --SfM.matcher "$matcher" \
    --SfM.max_num_features "$features" --SfM.num_threads "$threads" --SfM.max_image_size 240 > "$dir/out.txt" 2>&1 ||
    { echo "run_matcher_bench: $name failed:"; tail -5 "$dir/out.txt"; return 1; }
  end=$(date +%s.%N)
  echo "wall $(echo "$end - $start" | bc)" >> "$dir/out.txt"
  "$tools" camera_error "$scene/sparse" "$dir/ws/sparse" >> "$dir/out.txt"
}
# Seconds of the step lines "SfM: STEP X s" whose step matches REGEX.
step_seconds() {  # OUT REGEX
  awk -v re="$2" '$1 == "SfM:" && $2 ~ re && $NF == "s" { s += $(NF-1) } END { printf "%.1f", s }' "$1"
}

rows=()
base_pairs="" base_match="" base_total=""
for m in $matchers; do
  case "$m" in
    auto) run_sfm "$m" auto "$scene/images"; label="auto (PNG, no GPS)" ;;
    auto_gps) run_sfm "$m" auto "$scene/gps_images"; label="auto (the same views as JPEG with GPS)" ;;
    spatial) run_sfm "$m" spatial "$scene/gps_images"; label="spatial (JPEG with GPS)" ;;
    exhaustive|vocab_tree|sequential) run_sfm "$m" "$m" "$scene/images"; label="$m" ;;
    *) echo "run_matcher_bench: unknown matcher '$m'" >&2; exit 2 ;;
  esac
  out="$work/runs/$m/out.txt"
  chosen="$(grep -m1 '^SfM: matcher ' "$out" | sed -E 's/^SfM: matcher ([a-z_]+) \((.*)\): ([0-9]+) pairs matched, ([0-9]+) verified.*/\1|\2|\3|\4/')"
  IFS='|' read -r used reason pairs verified <<< "$chosen"
  registered="$(grep -m1 -oE '^SfM: [0-9]+ of [0-9]+' "$out" | sed 's/SfM: //')"
  match_s="$(step_seconds "$out" 'matcher$|vocab_tree_builder')"
  tree_s="$(step_seconds "$out" 'vocab_tree_builder')"
  total_s="$(awk '$1 == "wall" { printf "%.1f", $2 }' "$out")"
  read -r _ ncams _ diameter _ mean _ worst <<< "$(grep -m1 '^cameras ' "$out")"
  if [ "$m" = exhaustive ]; then base_pairs="$pairs" base_match="$match_s" base_total="$total_s"; fi
  ratio() { awk -v a="$1" -v b="$2" 'BEGIN { if (b > 0) printf "%.2fx", a / b; else print "-" }'; }
  err="$(awk -v m="$mean" -v w="$worst" -v d="$diameter" 'BEGIN { printf "%.3f%% / %.3f%%", 100 * m / d, 100 * w / d }')"
  tree_note=""
  [ "$tree_s" != "0.0" ] && tree_note=" (tree $tree_s s)"
  rows+=("| $label | $used ($reason) | $pairs | $(ratio "$pairs" "$base_pairs") | $verified | $registered | $err | $match_s$tree_note | $(ratio "$match_s" "$base_match") | $total_s | $(ratio "$total_s" "$base_total") |")
  echo "${rows[-1]}"
done

load_end="$(cut -d' ' -f1-3 /proc/loadavg)"
section="## Matching: pairs and time per matcher (issue 19)

\`mvs2 sfm\` (colmap 3.8, CPU) on one rendered scene, \`mvs2 synth ${synth_args[*]}\`: $views views of the objects scene on a hemisphere, in golden-angle spiral order (an unordered set: neighbours in file order are not neighbours in space). $features SIFT features per image (\`--SfM.max_num_features\`; the product's default is 8192: fewer keep exhaustive matching of $views views within half an hour here), $threads threads. Ratios are against exhaustive matching in the same run. Matching time includes building the vocabulary tree from the scene's own features (\`colmap vocab_tree_builder\`, \`SfmOptions\` defaults: at most 250,000 descriptors, one word per 25, 50 nearest images per image); SfM time is the whole \`mvs2 sfm\` (features, matching, mapper, undistortion to 240 px). Camera error: the registered cameras' centres against the exact ones after a similarity alignment, mean / max, in % of the cameras' diameter. The GPS row uses the same views written as JPEG (quality 95) with the exact centres as EXIF GPS, 1 scene unit = 10 m (\`bench/scene_tools gps_images\`). Machine: $machine; date $today; command \`bench/run_matcher_bench.sh${docs:+ --docs $docs} --views $views --matchers \"$matchers\"\` (MVS2_THREADS=$threads, MVS2_BENCH_FEATURES=$features). Load average (1, 5, 15 min) at the start $load_start, at the end $load_end.

| run | matcher used (why) | pairs matched | vs exhaustive | pairs verified | registered | camera error mean / max | matching s | vs exhaustive | SfM s | vs exhaustive |
|---|---|---|---|---|---|---|---|---|---|---|
$(printf '%s\n' "${rows[@]}")"
printf '%s\n' "$section"
if [ -n "$docs" ]; then
  replace_docs_section "$docs" "## Matching: pairs and time per matcher (issue 19)" "$section"
  echo "run_matcher_bench: wrote the section to $docs"
fi
