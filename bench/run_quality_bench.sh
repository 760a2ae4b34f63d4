#!/usr/bin/env bash
# The quality benchmark of issue 16: mvs2-pipeline's presets on scenes whose ground truth we have, with their
# exact cameras given as --sparse so that only the dense stages differ:
#   - rendered scenes of `mvs2 synth` (several kinds, camera paths, seeds, lighting gains and noise; none of them
#     a training scene), scored by `mvs2 eval cloud` inside each scene's evaluation box: precision / recall /
#     F-score at 0.2%, 0.5%, 1% and 2% of the box diagonal;
#   - the Middlebury rings templeSparseRing and dinoSparseRing (exact cameras, published bounding box; the ground
#     truth itself is withheld): points, the fraction inside the box and the points inside it.
# Each scene runs at --quality fast, default and high, and at default without the photometric refinement
# (--refine_views 0), the row that shows what the refinement does.
#
# Usage:
#   bench/run_quality_bench.sh [--docs docs/BENCHMARKS.md] [--only synth|middlebury] [--configs "fast default ..."]
# Environment: MVS2_BUILD_DIR (default build/), MVS2_BENCH_WORK (scratch folder; default a fresh temporary one,
# removed at the end; a given one is kept and reruns resume from the pipeline's stage records), MVS2_DATA (the
# shared data, default ../shared/data), MVS2_THREADS (default 2).
# About 25 minutes on 2 quiet cores.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck source=bench/lib.sh
source "$root/bench/lib.sh"
build="${MVS2_BUILD_DIR:-$root/build}"
data="${MVS2_DATA:-$root/../shared/data}"
threads="${MVS2_THREADS:-2}"
docs=""
only=""
configs="fast default high default_norefine"
while [ $# -gt 0 ]; do
  case "$1" in
    --docs) docs="$2"; shift 2 ;;
    --only) only="$2"; shift 2 ;;
    --configs) configs="$2"; shift 2 ;;
    *) echo "run_quality_bench: unknown argument '$1'" >&2; exit 2 ;;
  esac
done
if [ -n "${MVS2_BENCH_WORK:-}" ]; then
  work="$MVS2_BENCH_WORK"
  mkdir -p "$work"
else
  work="$(mktemp -d "${TMPDIR:-/tmp}/mvs2-quality-bench.XXXXXX")"
  trap 'rm -rf "$work"' EXIT
fi
pipeline="$build/pipelines/mvs2-pipeline"
mvs2="$build/pipelines/mvs2"
tools="$build/bench/scene_tools"
for exe in "$pipeline" "$mvs2" "$tools"; do
  [ -x "$exe" ] || { echo "run_quality_bench: $exe not found: build mvs2, mvs2-pipeline and scene_tools" >&2; exit 1; }
done
machine="$(machine_description)"
today="$(date +%Y-%m-%d)"
start_time=$SECONDS

# name | mvs2 synth flags. Seeds 301-305: no training or validation scene uses them (scripts/train_default.sh).
synth_scenes=(
  "objects_ring|--scene objects --path ring --views 16 --seed 301"
  "blocks_hemi|--scene blocks --path hemisphere --views 12 --seed 303 --brightness_jitter 0.1"
  "terrain_fwd|--scene terrain --path forward --views 10 --seed 304 --noise_sigma 1"
)
spot_flags="--mesh $data/meshes/spot/spot_triangulated.obj --texture $data/meshes/spot/spot_texture.png"

config_flags() {  # CONFIG -> mvs2-pipeline flags
  case "$1" in
    fast|default|high) echo "--quality $1" ;;
    default_norefine) echo "--quality default --refine_views 0" ;;
    *) echo "run_quality_bench: unknown config '$1'" >&2; exit 2 ;;
  esac
}
run_pipeline() {  # IMAGES SPARSE OUT LOG CONFIG
  # shellcheck disable=SC2046
  "$pipeline" "$1" "$3" --sparse "$2" --threads "$threads" $(config_flags "$5") > "$4" 2>&1 ||
    { cat "$4"; echo "run_quality_bench: the pipeline failed on $3" >&2; exit 1; }
}
summary_field() {  # LOG REGEX -> the rest of the matching summary line
  grep -m1 -E "$2" "$1" | sed -E "s/$2//"
}
per_view() {  # LOG STAGE VIEWS -> seconds per view
  awk -v s="$(seconds_of "$(stage_time "$1" "$2")")" -v n="$3" 'BEGIN { printf "%.2f", s / n }'
}

synth_rows=()
if [ "$only" != "middlebury" ]; then
  for entry in "${synth_scenes[@]}"; do
    name="${entry%%|*}"; flags="${entry#*|}"
    scene_dir="$work/scene_$name"
    if [ ! -f "$scene_dir/scene.json" ]; then
      extra=""
      case "$flags" in *"--scene mesh"*) extra="$spot_flags" ;; esac
      echo "run_quality_bench: rendering $name"
      # shellcheck disable=SC2086
      "$mvs2" synth --out "$scene_dir" $flags $extra --quiet
    fi
    views="$(find "$scene_dir/images" -type f | wc -l)"
    for config in $configs; do
      out="$work/${name}_$config"
      echo "run_quality_bench: $name, $config"
      run_pipeline "$scene_dir/images" "$scene_dir/sparse" "$out" "$out.log" "$config"
      "$mvs2" eval cloud --gt "$scene_dir/gt/points.ply" --pred "$out/fused.ply" --bbox "$scene_dir/scene.json" \
        --json "$out.eval.json" > /dev/null
      scores="$(grep '"tau_fraction"' "$out.eval.json" |
        sed -E 's/.*"precision": ([0-9.e+-]+), "recall": ([0-9.e+-]+), "fscore": ([0-9.e+-]+).*/\1 \2 \3/' |
        awk '{printf "%s%.3f (%.3f / %.3f)", (NR > 1 ? " | " : ""), $3, $1, $2}')"
      points="$(summary_field "$out.log" '^  points: +' | awk '{print $1}')"
      synth_rows+=("| $name ($views views) | $config | $(per_view "$out.log" depth "$views") | $(per_view "$out.log" fusion "$views") | $points | $scores |")
      echo "${synth_rows[-1]}"
    done
  done
fi

mb_rows=()
if [ "$only" != "synth" ]; then
  for scene in temple dino; do
    if ! middlebury_scene "$scene" "$data" || [ ! -d "$scene_dir" ]; then
      echo "run_quality_bench: $scene: not in $data, skipped"
      continue
    fi
    cameras="$work/${scene}_cameras"
    [ -f "$cameras/cameras.txt" ] || "$tools" middlebury_model "$scene_dir/$scene_par" 640 480 "$cameras" > /dev/null
    views="$(find "$scene_dir" -maxdepth 1 -name '*.png' | wc -l)"
    for config in $configs; do
      out="$work/${scene}_$config"
      echo "run_quality_bench: $scene, $config"
      run_pipeline "$scene_dir" "$cameras" "$out" "$out.log" "$config"
      # shellcheck disable=SC2086
      read -r _ points _ inside _ fraction <<< "$("$tools" bbox_fraction "$out/fused.ply" $scene_bbox)"
      mb_rows+=("| $scene ($views views) | $config | $(per_view "$out.log" depth "$views") | $points | $(awk -v f="$fraction" 'BEGIN { printf "%.1f%%", 100 * f }') | $inside |")
      echo "${mb_rows[-1]}"
    done
  done
fi

section="$(
  echo "## Quality: the presets on scenes with ground truth (issue 16)"
  echo
  echo "Machine: $machine; date $today; command \`bench/run_quality_bench.sh${docs:+ --docs $docs}${only:+ --only $only}\`"
  echo "(MVS2_THREADS=$threads, default weights, $(( (SECONDS - start_time) / 60 )) min in all). Every scene with its exact cameras (\`--sparse\`);"
  echo "\`default_norefine\` is \`--quality default --refine_views 0\`: the network's depth as it is. Times are the"
  echo "pipeline's depth and fusion stages divided by the views."
  if [ ${#synth_rows[@]} -gt 0 ]; then
    echo
    echo "Rendered scenes (\`mvs2 synth\`, seeds no training scene uses; flags in \`bench/run_quality_bench.sh\`), scored by"
    echo "\`mvs2 eval cloud\` inside each scene's evaluation box: F-score (precision / recall) at each fraction of the"
    echo "box's diagonal."
    echo
    echo "| scene | config | depth s / view | fusion s / view | points | F (P / R) @0.2% | @0.5% | @1% | @2% |"
    echo "|---|---|---|---|---|---|---|---|---|"
    printf '%s\n' "${synth_rows[@]}"
  fi
  if [ ${#mb_rows[@]} -gt 0 ]; then
    echo
    echo "Middlebury rings with their exact cameras (Seitz, Curless, Diebel, Scharstein and Szeliski): the ground truth"
    echo "is withheld, so the table shows the fused points, the fraction of them inside the published bounding box"
    echo "(cleanliness) and how many are inside (a stand-in for completeness)."
    echo
    echo "| scene | config | depth s / view | points | in box | points in box |"
    echo "|---|---|---|---|---|---|"
    printf '%s\n' "${mb_rows[@]}"
  fi
)"
echo
echo "$section"
if [ -n "$docs" ]; then
  replace_docs_section "$docs" "## Quality: the presets on scenes with ground truth (issue 16)" "$section"
  echo "run_quality_bench: wrote the section to $docs"
fi
