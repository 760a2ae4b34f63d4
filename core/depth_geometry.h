// Geometry on depth maps shared by the network (normal maps it writes), fusion and evaluation.
#pragma once

#include <cmath>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "core/camera.h"
#include "core/map.h"

namespace mvs2 {

// Pixel convention of dense maps (depth, normal, confidence, occlusion): COLMAP's dense stage. colmap
// patch_match_stereo writes and colmap stereo_fusion reads map pixel (row, col) as the image point
// x = col, y = row of the camera scaled to the map, not as the pixel centre (col + 0.5, row + 0.5) of the sparse
// model's corner convention (colmap_plugin/dense_io_colmap_test.cc shows the half-pixel error otherwise).
// Every map of the project follows COLMAP here, so that our maps and COLMAP's are interchangeable.
constexpr double kMapPixelOffset = 0.0;

// The image point (camera coordinates of the map-sized camera) that map pixel (row, col) samples.
inline Eigen::Vector2d MapPixelToImagePoint(int row, int col) {
  return Eigen::Vector2d(col + kMapPixelOffset, row + kMapPixelOffset);
}

// The map pixel (col, row) whose sample point is nearest to image point `uv` (may be outside the map).
inline Eigen::Vector2i ImagePointToMapPixel(const Eigen::Vector2d& uv) {
  return Eigen::Vector2i(static_cast<int>(std::floor(uv.x() - kMapPixelOffset + 0.5)),
                         static_cast<int>(std::floor(uv.y() - kMapPixelOffset + 0.5)));
}

// The camera of `camera` resized to the map's size (depth maps may be smaller than the images).
Camera CameraForMap(const Camera& camera, int map_width, int map_height);

// Camera-frame point of map pixel (row, col) (at MapPixelToImagePoint) with the map's depth.
Eigen::Vector3d BackProjectPixel(const Camera& camera, const DepthMap& depth, int row, int col);

// Normals from depth by central differences of back-projected neighbours (one-sided at borders and next to
// invalid pixels), in the camera frame and facing the camera; zero where a pixel or both neighbours along an
// axis are invalid, or where the neighbours jump by more than `max_relative_jump` of the depth (a depth
// discontinuity, where no surface normal exists). `camera` is resized to the map when sizes differ.
// `stride`: the neighbours are that many pixels away (> 1 averages out per-pixel depth noise, e.g. of a
// photometric refinement that moves each pixel on its own). `num_threads`: rows in parallel (-1 = all cores);
// the result does not depend on it. The camera must be of the pinhole family (undistorted).
NormalMap NormalsFromDepth(const DepthMap& depth, const Camera& camera, double max_relative_jump = 0.05,
                           int stride = 1, int num_threads = 1);

}  // namespace mvs2
