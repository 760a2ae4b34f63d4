#!/usr/bin/env bash
# Dense reconstruction of an existing COLMAP project: your SfM model is used as it is (no new SfM).
#
# Usage: examples/from_colmap_project.sh PROJECT OUT [more mvs2-pipeline options]
#   PROJECT  a COLMAP project folder with images/ (the photos the model was made from) and sparse/0/
#            (cameras, images and points3D, .bin or .txt), as COLMAP's GUI or `colmap mapper` writes it.
#            Set IMAGES=... and SPARSE=... to point elsewhere.
#   OUT      the dense workspace to create (never PROJECT itself: OUT gets its own undistorted images).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bin="${MVS2_BIN_DIR:-$root/build/pipelines}"
if [ $# -lt 2 ]; then
  echo "usage: $0 PROJECT OUT [mvs2-pipeline options]" >&2
  exit 2
fi
project="$1"
out="$2"
shift 2
images="${IMAGES:-$project/images}"
sparse="${SPARSE:-$project/sparse/0}"
[ -d "$sparse" ] || sparse="$project/sparse"
# mvs2-pipeline checks that every image of the model is in the photo folder, then undistorts (colmap
# image_undistorter), predicts depth, fuses, and writes the report.
"$bin/mvs2-pipeline" "$images" "$out" --sparse "$sparse" "$@"
