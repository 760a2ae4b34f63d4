#!/usr/bin/env bash
# MVS2 inside a COLMAP script: the usual COLMAP dense steps, with `colmap patch_match_stereo` replaced by
# `mvs2 patch_match_stereo` (network depth on a CPU, no CUDA needed) and `colmap stereo_fusion` by
# `mvs2 stereo_fusion` (or kept: COLMAP's fusion reads MVS2's maps as its own).
#
# Usage: examples/colmap_dropin.sh IMAGES WORKDIR [colmap|mvs2]   (the last argument picks the fusion; mvs2)
# Environment: MVS2_BIN_DIR (default build/pipelines), MVS2_WEIGHTS (checkpoint), MESH=0 (no Poisson mesh).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bin="${MVS2_BIN_DIR:-$root/build/pipelines}"
if [ $# -lt 2 ]; then
  echo "usage: $0 IMAGES WORKDIR [colmap|mvs2]" >&2
  exit 2
fi
images="$1"
work="$2"
fusion="${3:-mvs2}"
mkdir -p "$work/sparse"
export QT_QPA_PLATFORM="${QT_QPA_PLATFORM:-offscreen}"  # colmap's command-line steps without a display

# Sparse reconstruction: COLMAP as usual (skip these three if you already have WORKDIR/sparse/0).
if [ ! -d "$work/sparse/0" ]; then
  colmap feature_extractor --database_path "$work/database.db" --image_path "$images" \
    --ImageReader.single_camera 1 --SiftExtraction.use_gpu 0
  colmap exhaustive_matcher --database_path "$work/database.db" --SiftMatching.use_gpu 0
  colmap mapper --database_path "$work/database.db" --image_path "$images" --output_path "$work/sparse"
fi

# Dense workspace: COLMAP's undistorter (images/, sparse/, stereo/ with patch-match.cfg and fusion.cfg).
colmap image_undistorter --image_path "$images" --input_path "$work/sparse/0" --output_path "$work/dense" \
  --output_type COLMAP --max_image_size 1600

# Depth and normal maps where colmap patch_match_stereo writes them (stereo/depth_maps, stereo/normal_maps),
# plus stereo/confidence_maps and stereo/occlusion_maps.
"$bin/mvs2" patch_match_stereo --workspace_path "$work/dense" --workspace_format COLMAP \
  --PatchMatchStereo.geom_consistency true

if [ "$fusion" = colmap ]; then
  colmap stereo_fusion --workspace_path "$work/dense" --workspace_format COLMAP --input_type geometric \
    --output_path "$work/dense/fused.ply"
else
  "$bin/mvs2" stereo_fusion --workspace_path "$work/dense" --input_type geometric \
    --output_path "$work/dense/fused.ply"
fi

# A surface, as in COLMAP's own dense script (MESH=0 skips it).
if [ "${MESH:-1}" = 1 ]; then
  colmap poisson_mesher --input_path "$work/dense/fused.ply" --output_path "$work/dense/meshed-poisson.ply"
  echo "mesh: $work/dense/meshed-poisson.ply"
fi
echo "fused cloud: $work/dense/fused.ply"
