// Conversions between core's value types and tensors.
#pragma once

#include <torch/types.h>

#include "core/camera.h"
#include "core/image.h"
#include "core/map.h"
#include "core/pose.h"

namespace mvs2 {
namespace network {

// (3, 3) float K of a pinhole-family camera; throws naming the camera otherwise.
torch::Tensor IntrinsicsTensor(const Camera& camera);
// K for the network when its outputs are dense maps in core's map convention (core/depth_geometry.h): the
// network samples pixel (col, row) at K-point (col + 0.5, row + 0.5); moving the principal point by
// 0.5 - kMapPixelOffset makes that the camera's point (col + kMapPixelOffset, row + kMapPixelOffset), the one
// COLMAP's dense maps (and the image pixels COLMAP's patch-match reads) refer to.
torch::Tensor MapConventionIntrinsics(const Camera& camera);
// (4, 4) float world-to-camera matrix.
torch::Tensor PoseTensor(const Pose& pose);
// (3, H, W) float RGB in [0, 1].
torch::Tensor ImageTensor(const RgbImage& image);
// (H, W) or (1, H, W) float tensor to a depth-like map (copied to the CPU).
DepthMap TensorToMap(const torch::Tensor& map);
// (H, W) float tensor of a map.
torch::Tensor MapTensor(const DepthMap& map);

}  // namespace network
}  // namespace mvs2
