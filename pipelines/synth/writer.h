// Writes a rendered synthetic scene to disk:
//
//   DIR/images/NAME                      the rendered images, NAME = 0001.png, 0002.png, ...
//   DIR/sparse/{cameras,images,points3D}.bin   COLMAP model: one PINHOLE camera, exact poses, exact surface
//                                        points with their tracks (points seen by >= 2 views)
//   DIR/gt/depth/NAME.bin                COLMAP map file, z-depth, 0 = background (sky)
//   DIR/gt/normal/NAME.bin               COLMAP map file, unit normals in the camera frame facing the camera
//   DIR/gt/points.ply (+ .vis)           dense uniform surface samples in the evaluation region (scene.json
//                                        "bbox") seen by >= 2 views, in COLMAP's fused.ply layout; .vis lists
//                                        the views that see each point
//   DIR/gt/occlusion/REF--SRC.png        8-bit mask over REF's pixels: 0 = seen by SRC, 255 = hidden by
//                                        another surface in SRC, 128 = outside SRC's image, 64 = no surface
//   DIR/gt/occlusion/pairs.txt           one "REF SRC" line per mask: each view with its nearest views
//   DIR/scene.json                       what was rendered: options, shapes, light, cameras, bounding boxes,
//                                        scale, per-view gains (no timings: the bytes are deterministic)
#pragma once

#include <string>

#include "pipelines/synth/render.h"

namespace mvs2 {
namespace synth {

// The file name of the occlusion mask of view `ref` against view `src`: "0001.png--0002.png.png".
std::string OcclusionMaskName(const std::string& ref_name, const std::string& src_name);

// scene.json's contents.
std::string SceneJson(const SynthResult& result);

// Writes everything above into `dir` (created; existing files are replaced atomically).
void WriteSynthScene(const SynthResult& result, const std::string& dir);

}  // namespace synth
}  // namespace mvs2
