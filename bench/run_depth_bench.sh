#!/usr/bin/env bash
# The depth benchmark of issue 7 (bench/depth_bench.cc): renders held-out synthetic scenes with seeds that
# scripts/train_default.sh never uses (201-204; training uses 11-21, validation 101-102), then scores the
# trained weights, the same network untrained and the plane-sweep baseline on them, with the adaptation curve.
# The default configuration takes about 4-5 minutes on 2 quiet cores.
#
# Usage:
#   bench/run_depth_bench.sh [extra depth_bench flags, e.g. --docs docs/BENCHMARKS.md]
# Environment:
#   MVS2_BUILD_DIR      build folder with pipelines/mvs2 and bench/depth_bench (default build/)
#   MVS2_WEIGHTS        the trained checkpoint (default models/mvs2_default.pt)
#   MVS2_BENCH_WORK     scratch folder for the scenes and checkpoints (default $MVS2_BUILD_DIR/depth_bench)
#   MVS2_BENCH_SCENES   how many of the scenes below to use, 1-4 (default 4)
#   MVS2_BENCH_VIEWS    views per scene (default 10); MVS2_BENCH_SIZE WxH (default 320x240)
#   MVS2_BENCH_ADAPT    adaptation steps K to try, comma separated (default 0,20,50; empty: no curve)
#   MVS2_BENCH_ADAPT_SCENES  the curve on the first N scenes (default 2)
#   MVS2_BENCH_COMMAND  the command line the docs record (default: this script's, with the settings above)
#   MVS2_THREADS        threads of every method (default 2); OMP_WAIT_POLICY defaults to PASSIVE
# A tiny end-to-end check: MVS2_BENCH_SCENES=1 MVS2_BENCH_VIEWS=6 MVS2_BENCH_SIZE=160x120 MVS2_BENCH_ADAPT=0,2
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${MVS2_BUILD_DIR:-$root/build}"
weights="${MVS2_WEIGHTS:-$root/models/mvs2_default.pt}"
work="${MVS2_BENCH_WORK:-$build/depth_bench}"
num_scenes="${MVS2_BENCH_SCENES:-4}"
views="${MVS2_BENCH_VIEWS:-10}"
size="${MVS2_BENCH_SIZE:-320x240}"
adapt="${MVS2_BENCH_ADAPT-0,20,50}"
adapt_scenes="${MVS2_BENCH_ADAPT_SCENES:-2}"
threads="${MVS2_THREADS:-2}"
export OMP_WAIT_POLICY="${OMP_WAIT_POLICY:-PASSIVE}"
mvs2="$build/pipelines/mvs2"
bench="$build/bench/depth_bench"

for exe in "$mvs2" "$bench"; do
  [ -x "$exe" ] || { echo "run_depth_bench: $exe not found: build the 'mvs2' and 'depth_bench' targets (MVS2_BUILD_DIR)" >&2; exit 1; }
done
[ -f "$weights" ] || { echo "run_depth_bench: $weights not found: train it with scripts/train_default.sh, or set MVS2_WEIGHTS" >&2; exit 1; }
[[ "$size" =~ ^([0-9]+)x([0-9]+)$ ]] || { echo "run_depth_bench: MVS2_BENCH_SIZE must be WxH, got '$size'" >&2; exit 1; }
width="${BASH_REMATCH[1]}"; height="${BASH_REMATCH[2]}"
[[ "$num_scenes" =~ ^[1-4]$ ]] || { echo "run_depth_bench: MVS2_BENCH_SCENES must be 1-4, got '$num_scenes'" >&2; exit 1; }

# name | mvs2 synth flags: one scene of each kind the training saw, other seeds (so other textures, layouts,
# gains and noise). The spot mesh is left out: its shape and texture are the training's whatever the seed.
scenes=(
  "objects_ring_s201|--scene objects --path ring --seed 201 --elevation 30"
  "blocks_hemi_s202|--scene blocks --path hemisphere --seed 202 --brightness_jitter 0.1"
  "terrain_fwd_s203|--scene terrain --path forward --seed 203 --noise_sigma 1"
  "objects_fwd_s204|--scene objects --path forward --seed 204 --noise_sigma 1.5"
)
mkdir -p "$work"
args=()
for entry in "${scenes[@]:0:$num_scenes}"; do
  name="${entry%%|*}"; flags="${entry#*|}"
  dir="$work/${views}v_${width}x${height}/$name"
  if [ ! -f "$dir/scene.json" ]; then
    echo "run_depth_bench: rendering $name ($views views, ${width}x${height})"
    rm -rf "$dir"
    # shellcheck disable=SC2086
    "$mvs2" synth --out "$dir" $flags --views "$views" --width "$width" --height "$height" --gt_points 1000 \
      --num_threads "$threads" --quiet
  fi
  args+=(--scene "$dir")
done

# The command as the docs record it: the script, its flags and every setting that differs from the default.
command="bench/run_depth_bench.sh${*:+ $*}"
[ "$threads" = 2 ] || command="MVS2_THREADS=$threads $command"
[ "$adapt_scenes" = 2 ] || command="MVS2_BENCH_ADAPT_SCENES=$adapt_scenes $command"
[ "$adapt" = "0,20,50" ] || command="MVS2_BENCH_ADAPT=$adapt $command"
[ "$size" = 320x240 ] || command="MVS2_BENCH_SIZE=$size $command"
[ "$views" = 10 ] || command="MVS2_BENCH_VIEWS=$views $command"
[ "$num_scenes" = 4 ] || command="MVS2_BENCH_SCENES=$num_scenes $command"
command="${MVS2_BENCH_COMMAND:-$command}"
exec "$bench" "${args[@]}" --weights "$weights" --threads "$threads" --adapt_iters "$adapt" \
  --adapt_scenes "$adapt_scenes" --work "$work/checkpoints" --command "$command" "$@"
