#!/usr/bin/env bash
# Your own photos to a dense coloured point cloud with one command.
#
# Usage: examples/photos_to_cloud.sh PHOTOS OUT [more mvs2-pipeline options]
#   PHOTOS  a folder of photos of one scene (jpg/png/tif..., searched recursively; other files are skipped
#           with a warning). 20-100 overlapping photos taken around the object work well.
#   OUT     becomes a COLMAP dense workspace: OUT/fused.ply (+ .vis), OUT/report.html, OUT/sparse, OUT/stereo.
#
# Useful options (docs/PIPELINE.md has them all):
#   --quality fast       a first look in a few minutes (800 px images, 64 depth planes, local refinement against 1 view)
#   --quality high       2400 px images, 128 planes, refinement against 4 views (slowest, most complete)
#   --mesh               also OUT/meshed-poisson.ply (colmap poisson_mesher)
#   --matcher sequential photos taken along a path (video frames): match each with its successors only
#                        (above 150 photos auto already matches fewer pairs than all: spatial when they carry
#                        GPS, else a vocabulary tree of their features)
#   --single_camera 0    photos from several cameras or zoom settings
# Interrupt it at any time (Ctrl-C) and run the same command again: it resumes where it stopped.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bin="${MVS2_BIN_DIR:-$root/build/pipelines}"
if [ $# -lt 2 ]; then
  echo "usage: $0 PHOTOS OUT [mvs2-pipeline options]" >&2
  exit 2
fi
photos="$1"
out="$2"
shift 2
[ -x "$bin/mvs2-pipeline" ] || { echo "error: $bin/mvs2-pipeline not built (cmake --build build --target mvs2-pipeline)" >&2; exit 1; }
"$bin/mvs2-pipeline" "$photos" "$out" "$@"
echo "open $out/report.html in a browser; $out/fused.ply opens in MeshLab, CloudCompare or COLMAP's GUI"
