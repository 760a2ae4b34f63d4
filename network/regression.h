// Depth planes, soft-argmin regression and confidence.
//
// Each reference view's planes sit between its own depth_min and depth_max, uniformly in depth (or in inverse
// depth). The network works in the scale-free plane coordinate s in [0, 1] (plane k at s = k / (D - 1)), so
// one model serves scenes of any scale; ToDepth/FromDepth convert.
#pragma once

#include <torch/types.h>

namespace mvs2 {
namespace network {

// Plane depths (B, D) for depth ranges depth_min, depth_max (B,).
torch::Tensor PlaneDepths(const torch::Tensor& depth_min, const torch::Tensor& depth_max, int64_t num_depths,
                          bool inverse_depth);

// Plane coordinate s (B, 1, H, W) to depth, and back; depth_min, depth_max: (B,).
torch::Tensor ToDepth(const torch::Tensor& s, const torch::Tensor& depth_min, const torch::Tensor& depth_max,
                      bool inverse_depth);
torch::Tensor FromDepth(const torch::Tensor& depth, const torch::Tensor& depth_min, const torch::Tensor& depth_max,
                        bool inverse_depth);

// Soft-argmin: the expected plane coordinate sum_k s_k P_k of a probability volume prob (B, D, H, W) that sums
// to one along D. Returns (B, 1, H, W).
torch::Tensor SoftArgmin(const torch::Tensor& prob);

// MVSNet's confidence: the probability mass of the four planes around the estimate s (B, 1, H, W), i.e. planes
// floor(k) - 1 .. floor(k) + 2 with k = s (D - 1). Returns (B, 1, H, W) in [0, 1].
torch::Tensor ProbabilityMassAround(const torch::Tensor& prob, const torch::Tensor& s);

}  // namespace network
}  // namespace mvs2
