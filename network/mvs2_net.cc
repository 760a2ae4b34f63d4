#include <algorithm>
#include <chrono>

#include <torch/types.h>
#include <torch/nn/functional/padding.h>
#include <torch/nn/functional/upsampling.h>

#include "core/error.h"
#include "network/homography.h"
#include "network/model.h"
#include "network/regression.h"

namespace mvs2 {
namespace network {
namespace {

namespace F = torch::nn::functional;

class StageClock {
 public:
  explicit StageClock(double* total) : total_(total), start_(std::chrono::steady_clock::now()) {}
  ~StageClock() {
    if (total_ != nullptr) {
      *total_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
    }
  }

 private:
  double* total_;
  std::chrono::steady_clock::time_point start_;
};

double* Field(StageTimings* timings, double StageTimings::*field) {
  return timings == nullptr ? nullptr : &(timings->*field);
}

// Per-image, per-channel standardisation: the features see contrast, not absolute brightness.
torch::Tensor NormaliseImages(const torch::Tensor& images) {
  const torch::Tensor mean = images.mean({2, 3}, /*keepdim=*/true);
  const torch::Tensor std = images.std({2, 3}, /*unbiased=*/false, /*keepdim=*/true);
  return (images - mean) / (std + 1e-3);
}

}  // namespace

torch::Tensor BuildCostVolume(const torch::Tensor& ref, const torch::Tensor& warped, const torch::Tensor& valid) {
  MVS2_CHECK(ref.dim() == 3 && warped.dim() == 5 && valid.dim() == 4 && warped.size(1) == ref.size(0),
             "BuildCostVolume: ref " << ref.sizes() << ", warped " << warped.sizes() << ", valid " << valid.sizes()
                                     << " do not match");
  const int64_t S = warped.size(0);
  const torch::Tensor r = ref.unsqueeze(1);                          // (F, 1, h, w)
  const torch::Tensor count = 1.0 + valid.sum(0);                   // (D, h, w)
  const torch::Tensor mean = (r + warped.sum(0)) / count;           // (F, D, h, w)
  const torch::Tensor mean_sq = (r * r + (warped * warped).sum(0)) / count;
  const torch::Tensor variance = (mean_sq - mean * mean).clamp_min(0.0);
  const torch::Tensor seen = (count - 1.0).div(static_cast<double>(S)).unsqueeze(0);  // (1, D, h, w)
  return torch::cat({variance, seen}, 0).unsqueeze(0);
}

void CheckNetworkInput(const NetworkInput& input) {
  MVS2_CHECK(input.images.defined() && input.images.dim() == 4 && input.images.size(1) == 3,
             "network input: images must be (N, 3, H, W), got " << (input.images.defined() ? input.images.sizes()
                                                                                             : c10::IntArrayRef{}));
  const int64_t N = input.images.size(0);
  MVS2_CHECK(N >= 2, "network input: a group needs at least 2 views, got " << N);
  MVS2_CHECK(input.images.size(2) >= 1 && input.images.size(3) >= 1,
             "network input: empty images " << input.images.sizes());
  MVS2_CHECK(input.K.defined() && input.K.sizes() == c10::IntArrayRef({N, 3, 3}),
             "network input: K must be (" << N << ", 3, 3)");
  MVS2_CHECK(input.world_to_cam.defined() && input.world_to_cam.sizes() == c10::IntArrayRef({N, 4, 4}),
             "network input: world_to_cam must be (" << N << ", 4, 4)");
  MVS2_CHECK(input.depth_min.defined() && input.depth_max.defined() &&
                 input.depth_min.sizes() == c10::IntArrayRef({N}) && input.depth_max.sizes() == c10::IntArrayRef({N}),
             "network input: depth_min and depth_max must be (" << N << ",)");
  const torch::Tensor lo = input.depth_min.to(torch::kCPU, torch::kDouble);
  const torch::Tensor hi = input.depth_max.to(torch::kCPU, torch::kDouble);
  for (int64_t i = 0; i < N; ++i) {
    const double a = lo[i].item<double>(), b = hi[i].item<double>();
    MVS2_CHECK(std::isfinite(a) && std::isfinite(b) && a > 0.0 && b > a,
               "network input: view " << i << " has an invalid depth range [" << a << ", " << b << "]");
  }
}

MVS2NetImpl::MVS2NetImpl(const NetworkOptions& options) : options_(options) {
  options_.Check();
  features_ = register_module("features", FeatureNet(options_));
  regularizer_ =
      register_module("regularizer", CostRegularizer(options_.feature_channels, options_.regularizer_channels,
                                                      options_.reference_features));
  if (options_.spn_iterations > 0) {
    spn_ = register_module("spn", SpnRefinement(options_.guidance_channels, options_.spn_iterations));
  }
  if (options_.guided_upsampling) {
    upsampler_ = register_module("upsampler", GuidedUpsampler(options_.guidance_channels, options_.base_channels));
  }
}

Features MVS2NetImpl::ExtractFeatures(const torch::Tensor& images, StageTimings* timings) {
  MVS2_CHECK(images.defined() && images.dim() == 4 && images.size(1) == 3,
             "ExtractFeatures: images must be (N, 3, H, W), got " << (images.defined() ? images.sizes()
                                                                                      : c10::IntArrayRef{}));
  StageClock clock(Field(timings, &StageTimings::features_s));
  const int64_t H = images.size(2), W = images.size(3), r = kNetworkStride;
  const int64_t Hp = (H + r - 1) / r * r, Wp = (W + r - 1) / r * r;
  // Padding at the bottom and right keeps the intrinsics as they are.
  torch::Tensor padded = images;
  if (Hp != H || Wp != W) padded = F::pad(images, F::PadFuncOptions({0, Wp - W, 0, Hp - H}).mode(torch::kReplicate));
  return features_->forward(NormaliseImages(padded));
}

ReferenceOutput MVS2NetImpl::ForwardReference(const ReferenceInput& input, int64_t plane_chunk,
                                              StageTimings* timings) {
  MVS2_CHECK(input.ref.matching.defined() && input.ref.matching.size(0) == 1,
             "ForwardReference: the reference features must have batch 1");
  MVS2_CHECK(!input.src_matching.empty(), "ForwardReference: a reference needs at least one source");
  const int64_t H = input.height, W = input.width, r = kNetworkStride;
  const int64_t Hp = (H + r - 1) / r * r, Wp = (W + r - 1) / r * r;
  const int64_t h = Hp / r, w = Wp / r;
  MVS2_CHECK(input.ref.matching.size(2) == h && input.ref.matching.size(3) == w,
             "ForwardReference: reference features " << input.ref.matching.sizes() << " do not match the image size "
                                                      << W << "x" << H);
  int64_t S = 0;
  for (const torch::Tensor& m : input.src_matching) S += m.size(0);
  MVS2_CHECK(input.K_src.size(0) == S && input.world_to_src.size(0) == S,
             "ForwardReference: " << S << " source feature maps, K_src " << input.K_src.sizes() << ", world_to_src "
                                  << input.world_to_src.sizes());
  const bool inverse = options_.inverse_depth;
  const int64_t D = options_.num_depths;
  const torch::Tensor ref_matching = input.ref.matching[0];

  torch::Tensor cost;
  {
    StageClock clock(Field(timings, &StageTimings::warping_s));
    const torch::Tensor K_ref = ScaleIntrinsics(input.K_ref, 1.0 / r, 1.0 / r);
    const torch::Tensor K_src = ScaleIntrinsics(input.K_src, 1.0 / r, 1.0 / r);
    torch::Tensor R, t;
    RelativePoses(input.world_to_ref, input.world_to_src, &R, &t);
    const torch::Tensor planes = PlaneDepths(input.depth_min, input.depth_max, D, inverse)[0];
    // All sources warped onto planes [d0, d1) of the reference, (S, F, d1 - d0, h, w), one grid_sample per
    // entry of src_matching.
    auto warp = [&](int64_t d0, int64_t d1, torch::Tensor* warped, torch::Tensor* valid) {
      std::vector<torch::Tensor> warped_parts, valid_parts;
      int64_t first = 0;
      for (const torch::Tensor& m : input.src_matching) {
        const int64_t n = m.size(0);
        torch::Tensor wp, vp;
        WarpOntoPlanes(m, K_ref, K_src.slice(0, first, first + n), R.slice(0, first, first + n),
                       t.slice(0, first, first + n), planes.slice(0, d0, d1), h, w, &wp, &vp);
        warped_parts.push_back(wp);
        valid_parts.push_back(vp);
        first += n;
      }
      *warped = warped_parts.size() == 1 ? warped_parts[0] : torch::cat(warped_parts, 0);
      *valid = valid_parts.size() == 1 ? valid_parts[0] : torch::cat(valid_parts, 0);
    };
    if (plane_chunk <= 0 || plane_chunk >= D) {
      torch::Tensor warped, valid;
      warp(0, D, &warped, &valid);
      cost = BuildCostVolume(ref_matching, warped, valid);
    } else {
      // Every voxel of the variance volume depends on its own plane only, so chunks fill it exactly.
      cost = torch::empty({1, ref_matching.size(0) + 1, D, h, w}, ref_matching.options());
      for (int64_t d0 = 0; d0 < D; d0 += plane_chunk) {
        const int64_t d1 = std::min(D, d0 + plane_chunk);
        torch::Tensor warped, valid;
        warp(d0, d1, &warped, &valid);
        cost.slice(2, d0, d1).copy_(BuildCostVolume(ref_matching, warped, valid));
      }
    }
  }
  torch::Tensor s0, confidence;
  {
    StageClock clock(Field(timings, &StageTimings::regularization_s));
    // Inference takes the lean path (less memory and time); training keeps autograd's graph.
    const torch::Tensor logits = !is_training() && !torch::GradMode::is_enabled()
                                     ? regularizer_->ForwardInference(std::move(cost), input.ref.matching)
                                     : regularizer_->forward(cost, input.ref.matching);
    cost = torch::Tensor();
    const torch::Tensor prob = torch::softmax(logits, 1);  // (1, D, h, w)
    s0 = SoftArgmin(prob);
    confidence = ProbabilityMassAround(prob, s0);
  }
  ReferenceOutput output;
  {
    StageClock clock(Field(timings, &StageTimings::refinement_s));
    const torch::Tensor& guidance = input.ref.guidance;
    const torch::Tensor s1 = spn_ ? spn_->forward(s0, confidence, guidance) : s0;
    torch::Tensor s_full;
    if (upsampler_) {
      s_full = upsampler_->forward(s1, guidance, input.ref.fine);
    } else {
      s_full = F::interpolate(s1, F::InterpolateFuncOptions()
                                      .size(std::vector<int64_t>{Hp, Wp})
                                      .mode(torch::kBilinear)
                                      .align_corners(false));
    }
    const torch::Tensor conf_full = F::interpolate(confidence, F::InterpolateFuncOptions()
                                                                   .size(std::vector<int64_t>{Hp, Wp})
                                                                   .mode(torch::kBilinear)
                                                                   .align_corners(false));
    const torch::Tensor& lo = input.depth_min;
    const torch::Tensor& hi = input.depth_max;
    output.depth = ToDepth(s_full, lo, hi, inverse).slice(2, 0, H).slice(3, 0, W);
    output.confidence = conf_full.slice(2, 0, H).slice(3, 0, W);
    output.coarse_depth = ToDepth(s0, lo, hi, inverse);
    output.refined_depth = ToDepth(s1, lo, hi, inverse);
  }
  return output;
}

NetworkOutput MVS2NetImpl::forward(const NetworkInput& input, StageTimings* timings) {
  CheckNetworkInput(input);
  const int64_t N = input.images.size(0), H = input.images.size(2), W = input.images.size(3);
  const Features features = ExtractFeatures(input.images, timings);

  std::vector<torch::Tensor> depths, confidences, coarse, refined;
  for (int64_t i = 0; i < N; ++i) {
    std::vector<int64_t> others;
    for (int64_t j = 0; j < N; ++j)
      if (j != i) others.push_back(j);
    const torch::Tensor src =
        torch::tensor(others, torch::TensorOptions().dtype(torch::kLong).device(input.K.device()));
    ReferenceInput reference;
    reference.ref.matching = features.matching.slice(0, i, i + 1);
    reference.ref.guidance = features.guidance.slice(0, i, i + 1);
    reference.ref.fine = features.fine.slice(0, i, i + 1);
    reference.src_matching = {features.matching.index_select(0, src)};
    reference.K_ref = input.K[i];
    reference.K_src = input.K.index_select(0, src);
    reference.world_to_ref = input.world_to_cam[i];
    reference.world_to_src = input.world_to_cam.index_select(0, src);
    reference.depth_min = input.depth_min.slice(0, i, i + 1);
    reference.depth_max = input.depth_max.slice(0, i, i + 1);
    reference.height = H;
    reference.width = W;
    const ReferenceOutput out = ForwardReference(reference, 0, timings);
    depths.push_back(out.depth);
    confidences.push_back(out.confidence);
    coarse.push_back(out.coarse_depth);
    refined.push_back(out.refined_depth);
  }
  NetworkOutput output;
  output.depth = torch::cat(depths, 0);
  output.confidence = torch::cat(confidences, 0);
  output.coarse_depth = torch::cat(coarse, 0);
  output.refined_depth = torch::cat(refined, 0);
  return output;
}

}  // namespace network
}  // namespace mvs2
