// Cross-view depth consistency (paper section 3.2; DESIGN.md "Occlusion"): for views i and j, D_i is warped
// into j, D_j is read there, and the point of D_j is warped back into i. Where the returned depth D''_{j->i}
// differs from D_i by more than tau (or lands more than pixel_tau away, or the two rays meet at less than
// min_triangulation_angle_deg), the pixel is occluded in j or invalid for the pair. At test time the count of consistent neighbours is the "geometric" filter.
#pragma once

#include <torch/types.h>

#include "network/network_options.h"

namespace mvs2 {
namespace network {

struct ConsistencyResult {
  torch::Tensor reprojected_depth;  // (N, N, H, W): [i][j] = D''_{j->i}; differentiable in D_i and D_j
  torch::Tensor relative_error;     // (N, N, H, W): |D_i - D''_{j->i}| / D_i (0 where not computable)
  torch::Tensor pixel_error;        // (N, N, H, W): distance in pixels of i between p and its return
  torch::Tensor consistent;         // (N, N, H, W) float 0/1: pixel of i consistent with view j (0 on i == j)
  torch::Tensor count;              // (N, H, W): consistent neighbours of each pixel
  torch::Tensor valid;              // (N, H, W) float 0/1: count >= min_consistent_views and D_i > 0
};

// depth: (N, 1, H, W) z-depths (<= 0: none); K: (N, 3, 3) at H x W; world_to_cam: (N, 4, 4).
// pairs: optional (N, N) 0/1 tensor choosing which neighbours j to test for each i (default: all j != i).
ConsistencyResult CrossViewConsistency(const torch::Tensor& depth, const torch::Tensor& K,
                                       const torch::Tensor& world_to_cam, const ConsistencyOptions& options,
                                       const torch::Tensor& pairs = torch::Tensor());

}  // namespace network
}  // namespace mvs2
