// Geometry on depth maps shared by the network (normal maps it writes), fusion and evaluation.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "core/camera.h"
#include "core/map.h"

namespace mvs2 {

// The camera of `camera` resized to the map's size (depth maps may be smaller than the images).
Camera CameraForMap(const Camera& camera, int map_width, int map_height);

// Camera-frame point of pixel (row, col) at its centre (col + 0.5, row + 0.5) with the map's depth.
Eigen::Vector3d BackProjectPixel(const Camera& camera, const DepthMap& depth, int row, int col);

// Normals from depth by central differences of back-projected neighbours (one-sided at borders and next to
// invalid pixels), in the camera frame and facing the camera; zero where a pixel or both neighbours along an
// axis are invalid, or where the neighbours jump by more than `max_relative_jump` of the depth (a depth
// discontinuity, where no surface normal exists). `camera` is resized to the map when sizes differ.
NormalMap NormalsFromDepth(const DepthMap& depth, const Camera& camera, double max_relative_jump = 0.05);

}  // namespace mvs2
