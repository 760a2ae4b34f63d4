#!/usr/bin/env bash
# The quick start: installs the dependencies, builds the two programs it needs (no tests), renders the default
# synthetic scene, reconstructs it from its raw images with mvs2-pipeline (real SfM, network depth, fusion), and
# scores the fused cloud against the scene's exact surface. Needs the default weights (models/mvs2_default.pt)
# or MVS2_WEIGHTS; without them mvs2-pipeline stops with the missing-weights error before any work.
#
# Usage: scripts/demo.sh [extra mvs2-pipeline options, e.g. --quality fast]
# Environment: MVS2_BUILD_DIR (default build/), MVS2_DEMO_DIR (default demo/), MVS2_WEIGHTS (a checkpoint other
# than models/mvs2_default.pt). Rerunning resumes: the scene is kept, finished pipeline stages are skipped.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${MVS2_BUILD_DIR:-$root/build}"
demo="${MVS2_DEMO_DIR:-$root/demo}"
start=$(date +%s)
stamp() { echo "== demo: $* ($(( $(date +%s) - start )) s)"; }

stamp "installing dependencies"
"$root/scripts/install_deps.sh" --no-tests  # no test tools (GoogleTest, Chromium): less to download

stamp "building mvs2 and mvs2-pipeline in $build"
export CCACHE_BASEDIR="$root" CCACHE_NOHASHDIR=1
if [ ! -f "$build/CMakeCache.txt" ]; then
  cmake -S "$root" -B "$build" -DCMAKE_BUILD_TYPE=Release -DMVS2_BUILD_TESTS=OFF >/dev/null
fi
cmake --build "$build" --target mvs2 mvs2-pipeline -j "$(nproc)"
mvs2="$build/pipelines/mvs2"
pipeline="$build/pipelines/mvs2-pipeline"

if [ ! -f "$demo/scene/scene.json" ]; then
  stamp "rendering the default synthetic scene into $demo/scene"
  rm -rf "$demo/scene"
  "$mvs2" synth --out "$demo/scene"
else
  stamp "the scene $demo/scene exists, kept"
fi

# SfM sees only the raw images; its model is in a frame of its own (any similarity of the scene's). To score the
# cloud against the scene's surface, --align_to moves the model into the scene's frame by the similarity that
# best maps the SfM camera centres onto the true ones (7 numbers), before depth; the dense result is untouched.
stamp "mvs2-pipeline $demo/scene/images $demo/out"
"$pipeline" "$demo/scene/images" "$demo/out" --align_to "$demo/scene/sparse" "$@"

stamp "scoring $demo/out/fused.ply against the scene's ground truth"
"$mvs2" eval cloud --gt "$demo/scene/gt/points.ply" --pred "$demo/out/fused.ply" --bbox "$demo/scene/scene.json" \
  --json "$demo/out/eval_cloud.json"
stamp "done: cloud $demo/out/fused.ply, report $demo/out/report.html, scores $demo/out/eval_cloud.json"
