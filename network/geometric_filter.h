// The test-time geometric filter of one depth map against one neighbour's, torch-free: what
// CrossViewConsistency (network/consistency.h) computes in its nearest mode for one pair, as a loop over the
// pixels. SceneInference::FilterGeometric checks every reference against up to all of its neighbours; as a
// dozen full-resolution tensor operations per pair that took 0.05 s per 640x480 view and source on 2 cores.
#pragma once

#include "core/camera.h"
#include "core/image.h"
#include "core/map.h"
#include "core/pose.h"
#include "network/network_options.h"

namespace mvs2 {
namespace network {

// Which pixels of `ref` (the reference's depth, 0 = none; at its camera's size) the neighbour's depth `src`
// confirms: the pixel's point projects into the neighbour in front of it, the neighbour's depth at the nearest
// pixel there, back-projected through the projection itself (not the pixel's centre) and brought back into the
// reference, lands within options.pixel_tau pixels of the pixel (<= 0: not checked) at a depth within
// options.depth_tau of the pixel's (relative), and the two rays meet at options.min_triangulation_angle_deg or
// more. Maps follow the dense maps' pixel convention (core/depth_geometry.h); both cameras are pinhole-family
// cameras of their maps' sizes. options.bilinear must be false (the training's differentiable mode). Rows run on
// num_threads (-1 = all cores); the result does not depend on it.
Mask ConsistentWithNeighbour(const DepthMap& ref, const Camera& ref_camera, const Pose& ref_pose, const DepthMap& src,
                             const Camera& src_camera, const Pose& src_pose, const ConsistencyOptions& options,
                             int num_threads);

}  // namespace network
}  // namespace mvs2
