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
      register_module("regularizer", CostRegularizer(options_.feature_channels, options_.regularizer_channels));
  if (options_.spn_iterations > 0) {
    spn_ = register_module("spn", SpnRefinement(options_.guidance_channels, options_.spn_iterations));
  }
  if (options_.guided_upsampling) {
    upsampler_ = register_module("upsampler", GuidedUpsampler(options_.guidance_channels, options_.base_channels));
  }
}

NetworkOutput MVS2NetImpl::forward(const NetworkInput& input, StageTimings* timings) {
  CheckNetworkInput(input);
  const int64_t N = input.images.size(0), H = input.images.size(2), W = input.images.size(3);
  const int64_t r = kNetworkStride;
  const int64_t Hp = (H + r - 1) / r * r, Wp = (W + r - 1) / r * r;
  const int64_t h = Hp / r, w = Wp / r;
  const bool inverse = options_.inverse_depth;

  Features features;
  {
    StageClock clock(Field(timings, &StageTimings::features_s));
    // Padding at the bottom and right keeps the intrinsics as they are.
    torch::Tensor images = input.images;
    if (Hp != H || Wp != W) images = F::pad(images, F::PadFuncOptions({0, Wp - W, 0, Hp - H}).mode(torch::kReplicate));
    features = features_->forward(NormaliseImages(images));
  }
  const torch::Tensor K_features = ScaleIntrinsics(input.K, 1.0 / r, 1.0 / r);

  std::vector<torch::Tensor> depths, confidences, coarse, refined;
  for (int64_t i = 0; i < N; ++i) {
    torch::Tensor cost;
    {
      StageClock clock(Field(timings, &StageTimings::warping_s));
      std::vector<int64_t> others;
      for (int64_t j = 0; j < N; ++j)
        if (j != i) others.push_back(j);
      const torch::Tensor src = torch::tensor(others, torch::TensorOptions().dtype(torch::kLong).device(input.K.device()));
      torch::Tensor R, t, warped, valid;
      RelativePoses(input.world_to_cam[i], input.world_to_cam.index_select(0, src), &R, &t);
      const torch::Tensor planes =
          PlaneDepths(input.depth_min.slice(0, i, i + 1), input.depth_max.slice(0, i, i + 1), options_.num_depths,
                      inverse)[0];
      WarpOntoPlanes(features.matching.index_select(0, src), K_features[i], K_features.index_select(0, src), R, t,
                     planes, h, w, &warped, &valid);
      cost = BuildCostVolume(features.matching[i], warped, valid);
    }
    torch::Tensor s0, confidence;
    {
      StageClock clock(Field(timings, &StageTimings::regularization_s));
      const torch::Tensor logits = regularizer_->forward(cost, features.matching.slice(0, i, i + 1));
      const torch::Tensor prob = torch::softmax(logits, 1);  // (1, D, h, w)
      cost = torch::Tensor();
      s0 = SoftArgmin(prob);
      confidence = ProbabilityMassAround(prob, s0);
    }
    {
      StageClock clock(Field(timings, &StageTimings::refinement_s));
      const torch::Tensor guidance = features.guidance.slice(0, i, i + 1);
      const torch::Tensor s1 = spn_ ? spn_->forward(s0, confidence, guidance) : s0;
      torch::Tensor s_full;
      if (upsampler_) {
        s_full = upsampler_->forward(s1, guidance, features.fine.slice(0, i, i + 1));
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
      const torch::Tensor lo = input.depth_min.slice(0, i, i + 1), hi = input.depth_max.slice(0, i, i + 1);
      depths.push_back(ToDepth(s_full, lo, hi, inverse).slice(2, 0, H).slice(3, 0, W));
      confidences.push_back(conf_full.slice(2, 0, H).slice(3, 0, W));
      coarse.push_back(ToDepth(s0, lo, hi, inverse));
      refined.push_back(ToDepth(s1, lo, hi, inverse));
    }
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
