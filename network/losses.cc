#include "network/losses.h"

#include <torch/nn/functional/padding.h>
#include <torch/nn/functional/pooling.h>
#include <torch/torch.h>

#include "core/error.h"
#include "network/consistency.h"
#include "network/homography.h"

namespace mvs2 {
namespace network {
namespace {

namespace F = torch::nn::functional;

constexpr double kPhiEpsilon = 0.001;

void CheckPair(const torch::Tensor& x, const torch::Tensor& y, const char* name) {
  MVS2_CHECK(x.dim() == 4 && x.sizes() == y.sizes(),
             name << ": inputs must be two (B, C, H, W) tensors of the same shape, got " << x.sizes() << " and "
                  << y.sizes());
}

// Forward differences along x and y, zero-padded on the far side to the input size.
torch::Tensor DiffX(const torch::Tensor& x) {
  return F::pad(x.slice(3, 1) - x.slice(3, 0, -1), F::PadFuncOptions({0, 1, 0, 0}));
}
torch::Tensor DiffY(const torch::Tensor& x) {
  return F::pad(x.slice(2, 1) - x.slice(2, 0, -1), F::PadFuncOptions({0, 0, 0, 1}));
}

torch::Tensor Pool3(const torch::Tensor& x) {
  return F::avg_pool2d(x, F::AvgPool2dFuncOptions(3).stride(1));
}

// Per-view mean of the depth over its pixels with depth > 0, (N, 1, 1, 1), never below 1e-6.
torch::Tensor MeanPositiveDepth(const torch::Tensor& depth) {
  const torch::Tensor has = (depth > 0).to(depth.scalar_type());
  return ((depth * has).sum({1, 2, 3}, true) / has.sum({1, 2, 3}, true).clamp_min(1.0)).clamp_min(1e-6);
}

torch::Tensor MaskedMean(const torch::Tensor& map, const torch::Tensor& mask) {
  return (map * mask).sum({1, 2, 3}) / mask.sum({1, 2, 3}).clamp_min(1.0);
}

}  // namespace

torch::Tensor RobustPenalty(const torch::Tensor& s) { return torch::sqrt(s * s + kPhiEpsilon * kPhiEpsilon); }

torch::Tensor RobustL1Map(const torch::Tensor& x, const torch::Tensor& y) {
  CheckPair(x, y, "RobustL1Map");
  return RobustPenalty(x - y).mean(1, /*keepdim=*/true);
}

torch::Tensor GradientDistanceMap(const torch::Tensor& x, const torch::Tensor& y) {
  CheckPair(x, y, "GradientDistanceMap");
  const torch::Tensor d = x - y;  // grad is linear: grad x - grad y = grad (x - y)
  return 0.5 * (RobustPenalty(DiffX(d)).mean(1, true) + RobustPenalty(DiffY(d)).mean(1, true));
}

torch::Tensor SsimDissimilarityMap(const torch::Tensor& x, const torch::Tensor& y) {
  CheckPair(x, y, "SsimDissimilarityMap");
  constexpr double C1 = 0.01 * 0.01, C2 = 0.03 * 0.03;
  const auto pad = F::PadFuncOptions({1, 1, 1, 1}).mode(torch::kReflect);
  const torch::Tensor xp = F::pad(x, pad), yp = F::pad(y, pad);
  const torch::Tensor mu_x = Pool3(xp), mu_y = Pool3(yp);
  const torch::Tensor sigma_x = Pool3(xp * xp) - mu_x * mu_x;
  const torch::Tensor sigma_y = Pool3(yp * yp) - mu_y * mu_y;
  const torch::Tensor sigma_xy = Pool3(xp * yp) - mu_x * mu_y;
  const torch::Tensor numerator = (2 * mu_x * mu_y + C1) * (2 * sigma_xy + C2);
  const torch::Tensor denominator = (mu_x * mu_x + mu_y * mu_y + C1) * (sigma_x + sigma_y + C2);
  return ((1 - numerator / denominator) / 2).clamp(0, 1).mean(1, true);
}

torch::Tensor SoftCensus(const torch::Tensor& images, int window) {
  MVS2_CHECK(images.dim() == 4, "SoftCensus: images must be (B, C, H, W), got " << images.sizes());
  MVS2_CHECK(window >= 3 && window % 2 == 1, "SoftCensus: window must be odd and at least 3, got " << window);
  const int r = window / 2;
  const torch::Tensor grey = images.mean(1, true) * 255.0;
  const torch::Tensor padded = F::pad(grey, F::PadFuncOptions({r, r, r, r}).mode(torch::kReplicate));
  // One conv whose k-th filter is (neighbour k) - (centre): all differences in one pass.
  torch::Tensor weight = torch::zeros({window * window, 1, window, window}, images.options());
  {
    torch::NoGradGuard no_grad;
    const torch::Tensor flat = weight.view({window * window, window * window});
    flat.fill_diagonal_(1.0);
    weight.select(2, r).select(2, r).sub_(1.0);
  }
  const int centre = r * window + r;
  const torch::Tensor keep =
      torch::cat({torch::arange(0, centre, torch::kLong), torch::arange(centre + 1, window * window, torch::kLong)});
  weight = weight.index_select(0, keep.to(images.device()));
  const torch::Tensor d = F::conv2d(padded, weight);
  return d / torch::sqrt(0.81 + d * d);
}

torch::Tensor CensusDistanceMap(const torch::Tensor& x, const torch::Tensor& y, int window) {
  CheckPair(x, y, "CensusDistanceMap");
  return RobustPenalty(SoftCensus(x, window) - SoftCensus(y, window)).mean(1, true);
}

torch::Tensor UnaryTerm(const torch::Tensor& target, const torch::Tensor& synthesized, const torch::Tensor& mask,
                        const LossOptions& options) {
  CheckPair(target, synthesized, "UnaryTerm");
  MVS2_CHECK(mask.dim() == 4 && mask.size(0) == target.size(0) && mask.size(1) == 1 &&
                 mask.size(2) == target.size(2) && mask.size(3) == target.size(3),
             "UnaryTerm: mask must be (B, 1, H, W) for images " << target.sizes() << ", got " << mask.sizes());
  const torch::Tensor m = mask.detach().to(target.scalar_type());
  const torch::Tensor filled = synthesized * m + target * (1 - m);
  torch::Tensor map = torch::zeros({target.size(0), 1, target.size(2), target.size(3)}, target.options());
  if (options.l1_weight > 0) map = map + options.l1_weight * RobustL1Map(target, filled);
  if (options.gradient_weight > 0) map = map + options.gradient_weight * GradientDistanceMap(target, filled);
  if (options.ssim_weight > 0) map = map + options.ssim_weight * SsimDissimilarityMap(target, filled);
  if (options.census_weight > 0) {
    map = map + options.census_weight * CensusDistanceMap(target, filled, options.census_window);
  }
  return MaskedMean(map, m);
}

torch::Tensor SmoothnessTerm(const torch::Tensor& depth, const torch::Tensor& images, const LossOptions& options) {
  MVS2_CHECK(depth.dim() == 4 && depth.size(1) == 1 && images.dim() == 4 && images.size(0) == depth.size(0) &&
                 images.size(2) == depth.size(2) && images.size(3) == depth.size(3),
             "SmoothnessTerm: depth " << depth.sizes() << " and images " << images.sizes() << " do not match");
  MVS2_CHECK(depth.size(2) >= 3 && depth.size(3) >= 3, "SmoothnessTerm: maps must be at least 3x3, got "
                                                           << depth.sizes());
  const torch::Tensor d = depth / MeanPositiveDepth(depth);
  auto first_x = [](const torch::Tensor& x) { return x.slice(3, 1) - x.slice(3, 0, -1); };
  auto first_y = [](const torch::Tensor& x) { return x.slice(2, 1) - x.slice(2, 0, -1); };
  auto second_x = [](const torch::Tensor& x) { return x.slice(3, 2) - 2 * x.slice(3, 1, -1) + x.slice(3, 0, -2); };
  auto second_y = [](const torch::Tensor& x) { return x.slice(2, 2) - 2 * x.slice(2, 1, -1) + x.slice(2, 0, -2); };
  auto term = [&](const torch::Tensor& image_diff, const torch::Tensor& depth_diff, double alpha) {
    return (torch::exp(-alpha * image_diff.abs().mean(1, true)) * depth_diff.abs()).mean({1, 2, 3});
  };
  return term(first_x(images), first_x(d), options.smoothness_alpha1) +
         term(first_y(images), first_y(d), options.smoothness_alpha1) +
         term(second_x(images), second_x(d), options.smoothness_alpha2) +
         term(second_y(images), second_y(d), options.smoothness_alpha2);
}

torch::Tensor DepthConsistencyTerm(const torch::Tensor& depth, const torch::Tensor& reprojected,
                                   const torch::Tensor& mask) {
  MVS2_CHECK(depth.dim() == 4 && depth.size(1) == 1 && depth.sizes() == reprojected.sizes() &&
                 depth.sizes() == mask.sizes(),
             "DepthConsistencyTerm: depth " << depth.sizes() << ", reprojected " << reprojected.sizes()
                                            << " and mask " << mask.sizes() << " must all be (P, 1, H, W)");
  const torch::Tensor unit = MeanPositiveDepth(depth).detach();
  return MaskedMean(RobustPenalty((depth - reprojected) / unit), mask.detach().to(depth.scalar_type()));
}

int64_t PairSyntheses::Index(int64_t i, int64_t j) const {
  for (size_t p = 0; p < pairs.size(); ++p) {
    if (pairs[p].first == i && pairs[p].second == j) return static_cast<int64_t>(p);
  }
  MVS2_THROW("PairSyntheses: no ordered pair (" << i << ", " << j << ")");
}

PairSyntheses SynthesizePairs(const torch::Tensor& images, const torch::Tensor& depth, const torch::Tensor& K,
                              const torch::Tensor& world_to_cam, const LossOptions& options, bool with_second,
                              bool with_depth) {
  options.Check();
  MVS2_CHECK(images.dim() == 4 && depth.dim() == 4 && depth.size(1) == 1 && images.size(0) == depth.size(0) &&
                 images.size(2) == depth.size(2) && images.size(3) == depth.size(3),
             "SynthesizePairs: images " << images.sizes() << " and depth " << depth.sizes() << " do not match");
  const int64_t N = images.size(0), C = images.size(1);
  MVS2_CHECK(N >= 2, "SynthesizePairs: need at least 2 views, got " << N);
  PairSyntheses out;
  std::vector<int64_t> is, js;
  std::vector<torch::Tensor> Rs, ts;
  for (int64_t i = 0; i < N; ++i) {
    for (int64_t j = 0; j < N; ++j) {
      if (i == j) continue;
      out.pairs.emplace_back(i, j);
      is.push_back(i);
      js.push_back(j);
      torch::Tensor R, t;
      RelativePoses(world_to_cam[i], world_to_cam[j].unsqueeze(0), &R, &t);
      Rs.push_back(R[0]);
      ts.push_back(t[0]);
    }
  }
  const torch::Tensor index_i = torch::tensor(is, torch::kLong).to(images.device());
  const torch::Tensor index_j = torch::tensor(js, torch::kLong).to(images.device());
  const torch::Tensor R = torch::stack(Rs), t = torch::stack(ts);
  const torch::Tensor K_i = K.index_select(0, index_i), K_j = K.index_select(0, index_j);
  const torch::Tensor D_i = depth.index_select(0, index_i);

  torch::Tensor valid;
  WarpWithDepth(images.index_select(0, index_j), D_i, K_i, K_j, R, t, &out.first, &valid);
  valid = valid.detach();

  // The unoccluded masks M_ij of the cross-view check, and D''_{j->i} (differentiable) for L_d.
  torch::Tensor occlusion = torch::ones_like(valid);
  torch::Tensor reprojected;
  if (options.use_occlusion_mask || with_depth) {
    ConsistencyOptions check;
    check.bilinear = true;
    check.depth_tau = options.occlusion_depth_tau;
    check.pixel_tau = options.occlusion_pixel_tau;
    check.min_consistent_views = 1;
    const ConsistencyResult result =
        CrossViewConsistency(with_depth ? depth : depth.detach(), K, world_to_cam, check);
    const int64_t H = depth.size(2), W = depth.size(3);
    const torch::Tensor flat_index = index_i * N + index_j;
    if (options.use_occlusion_mask) {
      occlusion = result.consistent.detach().view({N * N, 1, H, W}).index_select(0, flat_index);
    }
    if (with_depth) reprojected = result.reprojected_depth.view({N * N, 1, H, W}).index_select(0, flat_index);
  }
  if (options.use_occlusion_mask) {
    // Pairs whose mask keeps too little of what warps validly fall back to the validity alone.
    const torch::Tensor kept = (valid * occlusion).sum({1, 2, 3});
    const torch::Tensor coverage = kept / valid.sum({1, 2, 3}).clamp_min(1.0);
    const torch::Tensor use_mask = (coverage >= options.min_mask_coverage).to(valid.scalar_type()).view({-1, 1, 1, 1});
    occlusion = occlusion * use_mask + (1 - use_mask);
  }
  out.first_mask = valid * occlusion;

  if (with_second) {
    // I''_{j->i}: I'_{i->j} (the first synthesis of pair (j, i), living in j) warped back into i with D_i,
    // its mask carried along so a pixel needs both warps valid.
    std::vector<int64_t> reverse;
    for (const auto& pair : out.pairs) reverse.push_back(out.Index(pair.second, pair.first));
    const torch::Tensor index_reverse = torch::tensor(reverse, torch::kLong).to(images.device());
    const torch::Tensor carried =
        torch::cat({out.first.index_select(0, index_reverse), out.first_mask.index_select(0, index_reverse)}, 1);
    torch::Tensor warped, back_valid;
    WarpWithDepth(carried, D_i, K_i, K_j, R, t, &warped, &back_valid);
    out.second = warped.slice(1, 0, C);
    out.second_mask =
        (back_valid * out.first_mask * (warped.slice(1, C) > 0.999).to(valid.scalar_type())).detach();
  }
  if (with_depth) {
    out.reprojected_depth = reprojected;
    out.depth_mask = ((reprojected > 0) & (D_i > 0)).to(valid.scalar_type()).detach() * occlusion;
  }
  return out;
}

torch::Tensor ImageConsistencyTerm(const torch::Tensor& images, const PairSyntheses& syntheses,
                                   const LossOptions& options) {
  MVS2_CHECK(syntheses.second.defined(), "ImageConsistencyTerm: the syntheses have no second-order images");
  std::vector<int64_t> is;
  for (const auto& pair : syntheses.pairs) is.push_back(pair.first);
  const torch::Tensor targets = images.index_select(0, torch::tensor(is, torch::kLong).to(images.device()));
  return options.unary_weight * UnaryTerm(targets, syntheses.second, syntheses.second_mask, options);
}

torch::Tensor BrightnessConsistencyTerm(const torch::Tensor& images, const PairSyntheses& syntheses,
                                        const LossOptions& options) {
  MVS2_CHECK(syntheses.second.defined(), "BrightnessConsistencyTerm: the syntheses have no second-order images");
  const int64_t N = images.size(0);
  std::vector<int64_t> view, via_j, via_k;
  for (int64_t i = 0; i < N; ++i) {
    for (int64_t j = 0; j < N; ++j) {
      for (int64_t k = j + 1; k < N; ++k) {
        if (j == i || k == i) continue;
        view.push_back(i);
        via_j.push_back(syntheses.Index(i, j));
        via_k.push_back(syntheses.Index(i, k));
      }
    }
  }
  if (view.empty()) return torch::zeros({0}, images.options());
  auto index = [&images](const std::vector<int64_t>& v) { return torch::tensor(v, torch::kLong).to(images.device()); };
  const torch::Tensor own = images.index_select(0, index(view));
  const torch::Tensor mask_j = syntheses.second_mask.index_select(0, index(via_j));
  const torch::Tensor mask_k = syntheses.second_mask.index_select(0, index(via_k));
  // The target's holes take I_i, so its windows see no false edges either.
  const torch::Tensor target = syntheses.second.index_select(0, index(via_j)) * mask_j + own * (1 - mask_j);
  return options.unary_weight *
         UnaryTerm(target, syntheses.second.index_select(0, index(via_k)), mask_j * mask_k, options);
}

LossTerms ComputeUnsupervisedLoss(const NetworkInput& input, const NetworkOutput& output, const LossOptions& options) {
  options.Check();
  CheckNetworkInput(input);
  const torch::Tensor& images = input.images;
  const torch::Tensor& depth = output.depth;
  MVS2_CHECK(depth.defined() && depth.dim() == 4 && depth.size(0) == images.size(0) && depth.size(1) == 1 &&
                 depth.size(2) == images.size(2) && depth.size(3) == images.size(3),
             "ComputeUnsupervisedLoss: output.depth must be (N, 1, H, W) for images " << images.sizes() << ", got "
                                                                                    << depth.sizes());
  const int64_t N = images.size(0);
  const bool need_pairs = options.use_unary || options.use_image_consistency || options.use_depth_consistency ||
                          options.use_brightness_consistency;
  const bool with_second = options.use_image_consistency || options.use_brightness_consistency;
  PairSyntheses syntheses;
  if (need_pairs) {
    syntheses = SynthesizePairs(images, depth, input.K, input.world_to_cam, options, with_second,
                                options.use_depth_consistency);
  }
  LossTerms result;
  if (options.use_unary) {
    std::vector<int64_t> is;
    for (const auto& pair : syntheses.pairs) is.push_back(pair.first);
    const torch::Tensor targets = images.index_select(0, torch::tensor(is, torch::kLong).to(images.device()));
    result.terms.emplace_back("unary", options.unary_weight *
                                           UnaryTerm(targets, syntheses.first, syntheses.first_mask, options).sum());
  }
  if (options.use_smoothness) {
    // Each pair carries (L_s(i) + L_s(j)) / 2: every view appears in N - 1 pairs.
    result.terms.emplace_back("smoothness", options.smoothness_weight * 0.5 * static_cast<double>(N - 1) *
                                                SmoothnessTerm(depth, images, options).sum());
  }
  if (options.use_image_consistency) {
    result.terms.emplace_back("image_consistency", options.image_consistency_weight *
                                                       ImageConsistencyTerm(images, syntheses, options).sum());
  }
  if (options.use_depth_consistency) {
    std::vector<int64_t> is;
    for (const auto& pair : syntheses.pairs) is.push_back(pair.first);
    const torch::Tensor D_i = depth.index_select(0, torch::tensor(is, torch::kLong).to(depth.device()));
    result.terms.emplace_back(
        "depth_consistency",
        options.depth_consistency_weight *
            DepthConsistencyTerm(D_i, syntheses.reprojected_depth, syntheses.depth_mask).sum());
  }
  if (options.use_brightness_consistency) {
    result.terms.emplace_back("brightness_consistency", BrightnessConsistencyTerm(images, syntheses, options).sum());
  }
  result.total = torch::zeros({}, images.options());
  for (const auto& term : result.terms) result.total = result.total + term.second;
  return result;
}

}  // namespace network
}  // namespace mvs2
