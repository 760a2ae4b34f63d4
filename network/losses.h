// The unsupervised losses of MVS2 (paper section 3.3, DESIGN.md "Unsupervised losses"), every term a separate
// function so it can be tested and logged on its own; ComputeUnsupervisedLoss assembles them.
//
// Notation: ordered pair (i, j), i != j. I'_{j->i} is I_j warped into view i with D_i (first-order synthesis).
// I''_{j->i} is I_i warped into j with D_j and back into i with D_i (second-order synthesis through j); with
// exact depths it returns I_i wherever both warps see the surface. M_ij is the unoccluded mask of the pair:
// the cross-view depth check of consistency.h (bilinear, detached) times the warp validity.
// phi(s) = sqrt(s^2 + 0.001^2), so a perfect match costs 0.001 per robust term, not 0.
//
// Two readings where the paper's sums are not symmetric in the views (DESIGN.md asks for symmetry):
//  - L_s(i) is attached to the pairs (i, j), j > i, in the paper, so the last view would never be smoothed;
//    here each pair carries (L_s(i) + L_s(j)) / 2, the same total weight (N - 1) / 2 * sum_i L_s(i) spread
//    evenly over the views.
//  - L_b(i, j, k) is taken for every view i and every unordered pair {j, k} of other views (N (N-1)(N-2) / 2
//    comparisons, 3 for N = 3 as in the paper's sum), comparing I''_{j->i} with I''_{k->i}.
// L_m and L_b are "synthesis losses" between two images: w_u times the unary term (the smoothness part of a
// synthesis loss depends on no synthesised image, and is counted once, in L_s).
//
// Shapes: images (N, C, H, W) in [0, 1]; depth (N, 1, H, W) z-depths (<= 0: none); K (N, 3, 3) at H x W;
// world_to_cam (N, 4, 4). Batched maps are (B, ., H, W); "per-pixel maps" return (B, 1, H, W).
#pragma once

#include <string>
#include <utility>
#include <vector>

#include <torch/types.h>

#include "network/loss_options.h"
#include "network/model.h"

namespace mvs2 {
namespace network {

// phi(s) = sqrt(s^2 + 0.001^2), elementwise: a robust, everywhere-differentiable L1.
torch::Tensor RobustPenalty(const torch::Tensor& s);

// Mean over channels of phi(x - y). x, y: (B, C, H, W) -> (B, 1, H, W).
torch::Tensor RobustL1Map(const torch::Tensor& x, const torch::Tensor& y);

// Mean over channels and the two image axes of phi(grad x - grad y), grad the forward difference; the last
// column (row) has no x (y) difference and counts as a perfect match there. (B, C, H, W) -> (B, 1, H, W).
torch::Tensor GradientDistanceMap(const torch::Tensor& x, const torch::Tensor& y);

// (1 - SSIM(x, y)) / 2 clamped to [0, 1], SSIM on 3x3 windows with reflection padding, C1 = 0.01^2,
// C2 = 0.03^2 (as in monodepth), averaged over channels. (B, C, H, W) -> (B, 1, H, W).
torch::Tensor SsimDissimilarityMap(const torch::Tensor& x, const torch::Tensor& y);

// Soft census transform (as in UnFlow): on the grey image g (mean of the channels, scaled to [0, 255]), for
// every neighbour n of a window x window patch (the centre excluded), (g(n) - g(p)) / sqrt(0.81 +
// (g(n) - g(p))^2); replicate padding. (B, C, H, W) -> (B, window^2 - 1, H, W). Invariant to a brightness
// offset by construction.
torch::Tensor SoftCensus(const torch::Tensor& images, int window);

// Mean over the window's neighbours of phi(C(x) - C(y)), C the soft census. (B, C, H, W) -> (B, 1, H, W).
torch::Tensor CensusDistanceMap(const torch::Tensor& x, const torch::Tensor& y, int window);

// The unary term L_u of the paper: per batch element, the mean over the mask of
//   l1_weight phi(I - I') + gradient_weight phi(grad I - grad I') + ssim_weight (1 - SSIM) / 2
//   + census_weight phi(C(I) - C(I')),
// I = target, I' = synthesized. Where the mask is 0, I' is replaced by I before the windowed terms see it, so
// holes of the warp do not make false edges; terms of weight 0 are not computed. An empty mask gives 0.
//   target, synthesized: (B, C, H, W); mask: (B, 1, H, W) 0/1 (not differentiated). Returns (B,).
torch::Tensor UnaryTerm(const torch::Tensor& target, const torch::Tensor& synthesized, const torch::Tensor& mask,
                        const LossOptions& options);

// The smoothness term L_s per view: mean of exp(-alpha1 |grad I|) |grad D| + exp(-alpha2 |grad^2 I|) |grad^2 D|
// over both axes (|grad I| averaged over channels; grad^2 the central second difference), D normalised by its
// mean over the pixels with depth > 0, so the term does not depend on the scene's scale.
//   depth: (N, 1, H, W); images: (N, C, H, W). Returns (N,).
torch::Tensor SmoothnessTerm(const torch::Tensor& depth, const torch::Tensor& images, const LossOptions& options);

// The depth consistency term L_d per pair: mean over the mask of phi((D - D'') / mean D), the mean over the
// pixels with depth > 0 (detached: a unit, not something to optimise).
//   depth, reprojected: (P, 1, H, W); mask: (P, 1, H, W) 0/1. Returns (P,).
torch::Tensor DepthConsistencyTerm(const torch::Tensor& depth, const torch::Tensor& reprojected,
                                   const torch::Tensor& mask);

// Everything the pair terms need, for all P = N (N - 1) ordered pairs at once.
struct PairSyntheses {
  std::vector<std::pair<int64_t, int64_t>> pairs;  // (i, j), i != j, in row-major order
  torch::Tensor first;              // (P, C, H, W): I'_{j->i}, differentiable in D_i
  torch::Tensor first_mask;         // (P, 1, H, W): warp valid and M_ij (detached 0/1)
  torch::Tensor second;             // (P, C, H, W): I''_{j->i}, differentiable in D_i and D_j (if computed)
  torch::Tensor second_mask;        // (P, 1, H, W): both warps valid and unoccluded
  torch::Tensor reprojected_depth;  // (P, 1, H, W): D''_{j->i} of consistency.h (if computed)
  torch::Tensor depth_mask;         // (P, 1, H, W): reprojection valid and M_ij
  // Index of the ordered pair (i, j) in the tensors above.
  int64_t Index(int64_t i, int64_t j) const;
};

// Warps every ordered pair and computes the masks. `second` and the depth part are computed only when asked.
PairSyntheses SynthesizePairs(const torch::Tensor& images, const torch::Tensor& depth, const torch::Tensor& K,
                              const torch::Tensor& world_to_cam, const LossOptions& options, bool with_second,
                              bool with_depth);

// The cross-view image consistency L_m per ordered pair (i, j): w_u * L_u(I_i, I''_{j->i}) over second_mask
// (the paper's L_m(j, i)). Needs syntheses with `second`. Returns (P,).
torch::Tensor ImageConsistencyTerm(const torch::Tensor& images, const PairSyntheses& syntheses,
                                   const LossOptions& options);

// The multi-view brightness consistency L_b: for every view i and unordered pair {j, k} of other views,
// w_u * L_u(I''_{j->i}, I''_{k->i}) over both second masks. Returns (T,), T = N (N-1)(N-2) / 2 (empty for N = 2),
// in the order i, then (j, k) with j < k.
torch::Tensor BrightnessConsistencyTerm(const torch::Tensor& images, const PairSyntheses& syntheses,
                                        const LossOptions& options);

struct LossTerms {
  torch::Tensor total;  // scalar: the sum of the terms below
  // Every enabled term, weighted and summed over its pairs as in the paper, in this order: "unary",
  // "smoothness", "image_consistency" (L_m), "depth_consistency" (L_d), "brightness_consistency" (L_b).
  std::vector<std::pair<std::string, torch::Tensor>> terms;
};

// The paper's total loss on the network's final depth: sum over pairs i < j of w_u (L_u(i,j) + L_u(j,i)) +
// w_s (L_s(i) + L_s(j)) / 2 + lambda_5 (L_m(i,j) + L_m(j,i)) + lambda_6 (L_d(i,j) + L_d(j,i)), plus the L_b
// comparisons; terms switched off in `options` are neither computed nor listed.
LossTerms ComputeUnsupervisedLoss(const NetworkInput& input, const NetworkOutput& output, const LossOptions& options);

}  // namespace network
}  // namespace mvs2
