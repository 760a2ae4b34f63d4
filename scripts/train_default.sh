#!/usr/bin/env bash
# The recipe of the shipped weights models/mvs2_default.pt: renders a varied set of synthetic training scenes
# (and held-out validation scenes with other seeds) into train_data/ (gitignored), then trains on them plus the
# one real scene whose licence allows shipped weights, shared/data/train/mary_rose (CC BY 4.0, Mark Boss,
# github.com/vork/maryRose; credited in the report). Everything is resumable: rendered scenes are kept, and
# `mvs2 train` continues from models/mvs2_default.pt.state when it exists, so rerunning this script after an
# interruption (or a reboot) picks up where it stopped.
#
# Usage:
#   scripts/train_default.sh [--background] [extra mvs2 train flags]
#     --background: run under nohup, detached; the log goes to $MVS2_TRAIN_DATA/train_default.log (for the
#                   default MVS2_TRAIN_OUT; otherwise $MVS2_TRAIN_DATA/NAME.log for models/NAME.pt)
# Environment:
#   MVS2_BUILD_DIR   build folder with pipelines/mvs2 (default build/)
#   MVS2_TRAIN_DATA  where the scenes are rendered (default train_data/)
#   MVS2_TRAIN_ITERS total iterations (default 30000; each is one 3-view group)
#   MVS2_THREADS     LibTorch threads (default 2). OMP_WAIT_POLICY defaults to PASSIVE: on a shared machine
#                    spinning OpenMP threads make 2 threads 5x slower than 1; passive ones are never slower.
#   MVS2_DEVICE      cpu or cuda (default cpu)
#   MVS2_SHARED_DATA the shared data folder (default ../shared/data from the project root)
#   MVS2_TRAIN_OUT   the checkpoint (default models/mvs2_default.pt; its state is that path + .state)
#   MVS2_TRAIN_REPORT the training report (default docs/training/mvs2_default.md)
#   MVS2_TRAIN_LOSS  the loss set of mvs2 train --loss (default full; the ablations of bench/run_ablation_bench.sh)
#   MVS2_VALIDATE_EVERY validation period in iterations (default 1000); MVS2_CHECKPOINT_MINUTES (default 10)
# Extra flags are passed to mvs2 train (e.g. --log_every 50); flags the script sets itself may not be repeated.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${MVS2_BUILD_DIR:-$root/build}"
data="${MVS2_TRAIN_DATA:-$root/train_data}"
iters="${MVS2_TRAIN_ITERS:-30000}"
threads="${MVS2_THREADS:-2}"
export OMP_WAIT_POLICY="${OMP_WAIT_POLICY:-PASSIVE}"
device="${MVS2_DEVICE:-cpu}"
shared="${MVS2_SHARED_DATA:-$root/../shared/data}"
out="${MVS2_TRAIN_OUT:-models/mvs2_default.pt}"
report="${MVS2_TRAIN_REPORT:-docs/training/mvs2_default.md}"
validate_every="${MVS2_VALIDATE_EVERY:-1000}"
checkpoint_minutes="${MVS2_CHECKPOINT_MINUTES:-10}"
loss="${MVS2_TRAIN_LOSS:-full}"
mvs2="$build/pipelines/mvs2"
# Logs: the historical names for the shipped weights, one pair per checkpoint name otherwise (so that several
# runs, e.g. the ablations, can train side by side).
run_name="$(basename "$out" .pt)"
if [ "$run_name" = "mvs2_default" ]; then log_name="train_default"; else log_name="$run_name"; fi

if [ "${1:-}" = "--background" ]; then
  shift
  mkdir -p "$data"
  nohup "$0" "$@" >>"$data/$log_name.log" 2>&1 </dev/null &
  echo "train_default: running in the background as PID $! ; log: $data/$log_name.log"
  echo "  stop it with: kill $! (it saves its state first); rerun this script to resume"
  exit 0
fi

[ -x "$mvs2" ] || { echo "train_default: $mvs2 not found: build the 'mvs2' target first (MVS2_BUILD_DIR)" >&2; exit 1; }
mkdir -p "$data"
cd "$root"
# From here on the data's paths are relative to the project root, the folder training runs in: the log and the
# report (docs/training/) name no folder of this machine.
data="$(realpath -m --relative-to="$root" "$data")"
shared="$(realpath -m --relative-to="$root" "$shared")"
mary_rose="$shared/train/mary_rose"
[ -d "$mary_rose/images" ] || { echo "train_default: $mary_rose not found (MVS2_SHARED_DATA)" >&2; exit 1; }

# name | mvs2 synth flags. Scenes, camera paths, elevations, lighting gains, noise and sizes all vary.
train_scenes=(
  "objects_ring_s11|--scene objects --path ring --seed 11 --views 16 --elevation 25"
  "objects_hemi_s12|--scene objects --path hemisphere --seed 12 --views 20 --brightness_jitter 0.1 --noise_sigma 2"
  "objects_fwd_s13|--scene objects --path forward --seed 13 --views 16 --width 480 --height 360"
  "blocks_ring_s14|--scene blocks --path ring --seed 14 --views 16 --elevation 40"
  "blocks_hemi_s15|--scene blocks --path hemisphere --seed 15 --views 20 --noise_sigma 1.5"
  "blocks_fwd_s16|--scene blocks --path forward --seed 16 --views 16 --brightness_jitter 0.15"
  "terrain_ring_s17|--scene terrain --path ring --seed 17 --views 16 --elevation 15 --width 512 --height 384"
  "terrain_fwd_s18|--scene terrain --path forward --seed 18 --views 16 --noise_sigma 1"
  "terrain_hemi_s19|--scene terrain --path hemisphere --seed 19 --views 20 --brightness_jitter 0.1"
  "spot_ring_s20|--scene mesh --path ring --seed 20 --views 16 --elevation 30"
  "spot_hemi_s21|--scene mesh --path hemisphere --seed 21 --views 20 --noise_sigma 1 --width 480 --height 360"
)
# Held out: other seeds (other textures and layouts), never trained on.
val_scenes=(
  "val_objects_ring_s101|--scene objects --path ring --seed 101 --views 12 --elevation 30"
  "val_blocks_hemi_s102|--scene blocks --path hemisphere --seed 102 --views 12 --brightness_jitter 0.1"
)
spot_flags="--mesh $shared/meshes/spot/spot_triangulated.obj --texture $shared/meshes/spot/spot_texture.png"

render() {  # name flags...
  local name="$1"; shift
  local out="$data/$name"
  if [ -f "$out/scene.json" ]; then return; fi
  local extra=""
  case "$*" in *"--scene mesh"*) extra="$spot_flags" ;; esac
  echo "train_default: rendering $name"
  rm -rf "$out"
  # Few dense ground-truth samples: training and depth validation do not use gt/points.ply.
  # shellcheck disable=SC2086
  "$mvs2" synth --out "$out" "$@" $extra --gt_points 20000 --quiet
}

workspaces=()
for entry in "${train_scenes[@]}"; do
  name="${entry%%|*}"; flags="${entry#*|}"
  # shellcheck disable=SC2086
  render "$name" $flags
  workspaces+=(--workspace "$data/$name")
done
workspaces+=(--workspace "$mary_rose")
val=()
for entry in "${val_scenes[@]}"; do
  name="${entry%%|*}"; flags="${entry#*|}"
  # shellcheck disable=SC2086
  render "$name" $flags
  val+=(--val_workspace "$data/$name")
done

echo "train_default: training $out for $iters iterations ($(date -u))"
# Crop, planes and seed are explicit so that a later change of the binary's defaults cannot make the saved
# state mismatch; about 1.4 s per iteration on this 2-core VM (docs/training/README.md).
exec "$mvs2" train "${workspaces[@]}" "${val[@]}" --out "$out" --iters "$iters" \
  --crop 160x128 --num_depths 48 --loss "$loss" --seed 1 --threads "$threads" --device "$device" \
  --checkpoint_minutes "$checkpoint_minutes" --validate_every "$validate_every" --val_groups 6 \
  --log "$data/${log_name}_train.log" --report "$report" "$@"
