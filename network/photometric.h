// Unsupervised view-synthesis losses: a masked L1 photometric term and an edge-aware smoothness term. The
// first pieces of paper section 3.3; the full set (gradient, SSIM and census terms, cross-view consistency
// losses) builds on these.
#pragma once

#include <torch/types.h>

namespace mvs2 {
namespace network {

// Mean over ordered pairs (i, j), i != j, of the masked mean |I_i - I'_{j->i}|, I'_{j->i} being I_j warped
// into view i with D_i; the mask is where the warp lands inside I_j (and `masks`, when given, (N, N, H, W)).
//   images: (N, C, H, W); depth: (N, 1, H, W); K: (N, 3, 3) at H x W; world_to_cam: (N, 4, 4).
torch::Tensor ViewSynthesisL1(const torch::Tensor& images, const torch::Tensor& depth, const torch::Tensor& K,
                              const torch::Tensor& world_to_cam, const torch::Tensor& masks = torch::Tensor());

// Mean of exp(-alpha |grad I|) |grad (D / mean D)| over both image axes: first-order, edge-aware, scale-free.
//   depth: (N, 1, H, W); images: (N, C, H, W).
torch::Tensor EdgeAwareSmoothness(const torch::Tensor& depth, const torch::Tensor& images, double alpha);

}  // namespace network
}  // namespace mvs2
