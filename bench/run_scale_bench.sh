#!/usr/bin/env bash
# The scale benchmark of issue 19: mvs2-pipeline on rendered scenes of growing size, with the local executor and
# through a one-node Slurm cluster started on this machine (--executor slurm: depth in chunks, fusion in tiles):
# wall time of each, the engine's overhead (Slurm's wall time over the local one), the largest peak memory of a
# depth chunk and of a fusion tile against the number of images, the tiles' views, and whether the two clouds
# are the same bytes. The scenes come with their exact model (--sparse): SfM is not timed here.
#
# Usage: bench/run_scale_bench.sh [--docs docs/BENCHMARKS.md] [--sizes "25 50 100"] [--chunk 10]
#                                 [--width 160 --height 120] [--scene objects --path ring] [--tiles N]
#                                 [--images_per_tile K]
# --tiles N: fusion tiles of the Slurm run (--slurm_num_tiles; default 0, one per 4 chunks).
# --images_per_tile K: instead, one tile per K images (rounded up) at every size, so that on a street (--path
# street, where more images make a longer street) a tile covers the same stretch at every size.
# Environment: MVS2_BUILD_DIR (default build/), MVS2_BENCH_WORK (default $MVS2_BUILD_DIR/scale_bench),
# MVS2_THREADS (default 2). Needs slurm-wlm and munge (scripts/install_deps.sh).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck source=bench/lib.sh
source "$root/bench/lib.sh"
build="${MVS2_BUILD_DIR:-$root/build}"
work="${MVS2_BENCH_WORK:-$build/scale_bench}"
threads="${MVS2_THREADS:-2}"
docs="" sizes="25 50 100" chunk=10 tiles=0 images_per_tile=0 width=160 height=120 scene=objects path=ring
while [ $# -gt 0 ]; do
  case "$1" in
    --docs) docs="$2"; shift 2 ;;
    --sizes) sizes="$2"; shift 2 ;;
    --chunk) chunk="$2"; shift 2 ;;
    --width) width="$2"; shift 2 ;;
    --height) height="$2"; shift 2 ;;
    --scene) scene="$2"; shift 2 ;;
    --path) path="$2"; shift 2 ;;
    --tiles) tiles="$2"; shift 2 ;;
    --images_per_tile) images_per_tile="$2"; shift 2 ;;
    *) echo "run_scale_bench: unknown argument '$1'" >&2; exit 2 ;;
  esac
done
pipeline="$build/pipelines/mvs2-pipeline"
mvs2="$build/pipelines/mvs2"
for exe in "$pipeline" "$mvs2"; do
  [ -x "$exe" ] || { echo "run_scale_bench: $exe not found (MVS2_BUILD_DIR)" >&2; exit 1; }
done
mkdir -p "$work"
cluster="$(mktemp -d /tmp/mvs2-slurm-XXXXXX)"
trap 'stop_slurm_cluster "$cluster"; rm -rf "$cluster"' EXIT
start_slurm_cluster "$cluster"
machine="$(machine_description)"
today="$(date +%Y-%m-%d)"
seconds() { awk -v a="$1" -v b="$2" 'BEGIN { printf "%.1f", b - a }'; }
# The largest peak_memory_gb of OUT's Slurm tasks PHASE-*.
peak_of() { cat "$1"/.mvs2/slurm/results/"$2"-*.txt | awk -F= '$1 == "peak_memory_gb" && $2 > m { m = $2 } END { printf "%.2f", m }'; }
rows=""
for n in $sizes; do
  dir="$work/n$n"
  rm -rf "$dir"
  mkdir -p "$dir"
  "$mvs2" synth --out "$dir/scene" --scene "$scene" --path "$path" --views "$n" --width "$width" --height "$height" \
    --supersample 1 --sparse_points $((n * 150)) --gt_points 3000 --occlusion_neighbors 0 --num_threads "$threads" --quiet
  common=("$dir/scene/images" --sparse "$dir/scene/sparse" --min_num_pixels 2 --threads "$threads")
  size_tiles="$tiles"
  [ "$images_per_tile" -gt 0 ] && size_tiles=$(( (n + images_per_tile - 1) / images_per_tile ))
  t0="$(date +%s.%N)"
  "$pipeline" "${common[0]}" "$dir/local" "${common[@]:1}" > "$dir/local.log" 2>&1
  t1="$(date +%s.%N)"
  "$pipeline" "${common[0]}" "$dir/slurm" "${common[@]:1}" --executor slurm --slurm_chunk_size "$chunk" --slurm_num_tiles "$size_tiles" \
    --slurm_poll_seconds 1 > "$dir/slurm.log" 2>&1
  t2="$(date +%s.%N)"
  local_s="$(seconds "$t0" "$t1")" slurm_s="$(seconds "$t1" "$t2")"
  local_peak="$(sed -nE 's/.*peak memory ([0-9.]+) GB \(mvs2-pipeline\).*/\1/p' "$dir/local.log")"
  chunks="$(sed -n 's/^chunks=//p' "$dir/slurm/.mvs2/slurm/jobs")" num_tiles="$(sed -n 's/^tiles=//p' "$dir/slurm/.mvs2/slurm/jobs")"
  work_s="$(cat "$dir"/slurm/.mvs2/slurm/status/* | awk '{ for (i = 2; i <= NF; i++) { split($i, kv, "="); v[kv[1]] = kv[2] }
             w += v["end"] - v["start"] } END { printf "%.1f", w }')"
  views="$(cat "$dir"/slurm/.mvs2/slurm/results/fusion_tile-*.txt | awk -F= '$1 == "views" { t = $2 } $1 == "views_outside" { o += $2; k++ }
          END { printf "%.0f of %d", t - o / k, t }')"
  same=no
  cmp -s "$dir/local/fused.ply" "$dir/slurm/fused.ply" && cmp -s "$dir/local/fused.ply.vis" "$dir/slurm/fused.ply.vis" && same=yes
  points="$(sed -nE 's/^  points: +([0-9]+).*/\1/p' "$dir/local.log")"
  overhead="$(awk -v a="$local_s" -v b="$slurm_s" 'BEGIN { printf "%+.1f", b - a }')"
  row="| $n | $local_s s | $local_peak GB | $slurm_s s ($overhead s) | $work_s s | $chunks x $chunk | $(peak_of "$dir/slurm" depth_photometric) / $(peak_of "$dir/slurm" depth_geometric) GB | $num_tiles | $views | $(peak_of "$dir/slurm" fusion_tile) GB | $points | $same |"
  echo "$row"
  rows+="$row"$'\n'
done
command="bench/run_scale_bench.sh --sizes \"$sizes\" --chunk $chunk --width $width --height $height --scene $scene --path $path --tiles $tiles"
tiles_text="tiles at the default (one per 4 chunks)"
[ "$tiles" -gt 0 ] && tiles_text="$tiles tiles (\`--slurm_num_tiles $tiles\`)"
if [ "$images_per_tile" -gt 0 ]; then
  command+=" --images_per_tile $images_per_tile"
  tiles_text="one tile per $images_per_tile images (\`--slurm_num_tiles\` N/$images_per_tile, rounded up)"
fi
section="## Scale: local executor against Slurm, chunks and tiles (issue 19)

Rendered scenes (\`mvs2 synth --scene $scene --path $path\`, ${width}x${height}, exact model as \`--sparse\`: SfM not
timed), the shipped weights, \`--min_num_pixels 2 --threads $threads\`. Slurm: a one-node cluster on the same machine
(\`bench/lib.sh\` \`start_slurm_cluster\`, the tests' configuration), \`--executor slurm --slurm_chunk_size $chunk\`,
$tiles_text. Wall times from the command's start to its summary; the overhead is
Slurm's wall time minus the local one (job start-up, \`mvs2-pipeline\` and LibTorch loading once per task, the
workspace re-read by every job, polling every second). Work: the sum of all tasks' times. Peak memory per task
from \`getrusage\` in the task (\`OUT/.mvs2/slurm/results\`). Views per tile: the views that can see a tile's region,
of all (the mean over tiles).

| images | local | local peak memory | Slurm (overhead) | Slurm work | chunks | depth chunk peak memory, photometric / geometric | tiles | views per tile | tile peak memory | points | same cloud |
|---|---|---|---|---|---|---|---|---|---|---|---|
${rows}
Machine: $machine; $today; \`$command\`.
"
echo "$section"
if [ -n "$docs" ]; then
  replace_docs_section "$docs" "## Scale: local executor against Slurm, chunks and tiles (issue 19)" "$section"
fi
