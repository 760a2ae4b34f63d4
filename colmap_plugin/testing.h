// Test fixtures for colmap_plugin: generated sparse models and field-by-field comparisons. Test-only: linked
// into the test executables, never into the library.
#pragma once

#include <cstdint>
#include <string>

#include "colmap_plugin/sparse_model.h"

namespace mvs2 {
namespace colmap {
namespace testing {

// A model with one camera of every model id 0-10 (random but plausible parameters), `num_images` images with
// scattered, non-contiguous ids, and `num_points` points whose tracks (2-4 images) are cross-referenced by the
// images' 2D points; each image also has 2D points without a 3D point, and one image has no 2D points at all.
// Geometry is not consistent (2D points are random): this is for format tests. Uses test::Rng().
Reconstruction MakeRandomModel(int num_images, int num_points);

// A consistent scene: `num_images` PINHOLE cameras (width x height, focal f) on a ring of radius `radius`
// around the origin at height `height_above`, looking at the origin; `num_points` points uniformly in a ball
// of radius `point_radius` at the origin, each observed (exact projection) by every camera that sees it
// inside the image. Images are named "view_NNN.png", ids 1..N, points 1..M.
struct RingSceneOptions {
  int num_images = 12;
  int num_points = 400;
  double radius = 1.0;
  double height_above = 0.3;
  double point_radius = 0.25;
  int width = 320;
  int height = 240;
  double focal = 300.0;
};
Reconstruction MakeRingScene(const RingSceneOptions& options);

// EXPECTs that two models hold the same records (matched by id, so order may differ), floats to `rel_tol`
// relative (absolute for values below 1). `context` goes into the failure messages.
void ExpectModelsNear(const Reconstruction& expected, const Reconstruction& actual, double rel_tol,
                      const std::string& context);

// An 8-bit grey TIFF of one strip, little-endian, written by hand, whose header may claim any size:
// `strip` bytes follow the IFD (compression 1 = none, 8 = deflate).
std::string HandWrittenTiff(uint32_t width, uint32_t height, uint16_t compression, const std::string& strip);

}  // namespace testing
}  // namespace colmap
}  // namespace mvs2
