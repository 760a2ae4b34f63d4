// SPN refinement and guided upsampling of the coarse depth (plane coordinate s).
#include <torch/nn/functional/activation.h>
#include <torch/nn/functional/padding.h>

#include "core/error.h"
#include "network/model.h"

namespace mvs2 {
namespace network {
namespace {

namespace F = torch::nn::functional;

// The 3x3 neighbourhood of every pixel of x (B, 1, h, w), border replicated: (B, 9, h, w), row-major, centre 4.
torch::Tensor Neighbourhood3x3(const torch::Tensor& x) {
  const int64_t h = x.size(2), w = x.size(3);
  const torch::Tensor padded = F::pad(x, F::PadFuncOptions({1, 1, 1, 1}).mode(torch::kReplicate));
  std::vector<torch::Tensor> shifted;
  shifted.reserve(9);
  for (int64_t dy = 0; dy < 3; ++dy)
    for (int64_t dx = 0; dx < 3; ++dx) shifted.push_back(padded.slice(2, dy, dy + h).slice(3, dx, dx + w));
  return torch::cat(shifted, 1);
}

}  // namespace

SpnRefinementImpl::SpnRefinementImpl(int64_t guidance_channels, int64_t iterations) : iterations_(iterations) {
  hidden_ = register_module("hidden", ConvBnRelu2d(guidance_channels + 2, guidance_channels, 3));
  affinity_ =
      register_module("affinity", torch::nn::Conv2d(torch::nn::Conv2dOptions(guidance_channels, 8, 3).padding(1)));
}

torch::Tensor SpnRefinementImpl::forward(const torch::Tensor& s, const torch::Tensor& confidence,
                                         const torch::Tensor& guidance) {
  const torch::Tensor a = affinity_->forward(hidden_->forward(torch::cat({guidance, s, confidence}, 1)));
  // sum |a_n| <= 1 keeps every step a contraction of s_k; small affinities leave s_0 nearly untouched.
  const torch::Tensor norm = a.abs().sum(1, /*keepdim=*/true).clamp_min(1.0);
  const torch::Tensor affinity = a / norm;                                      // (B, 8, h, w)
  const torch::Tensor centre = 1.0 - affinity.sum(1, /*keepdim=*/true);          // (B, 1, h, w)
  const torch::Tensor anchored = centre * s;
  torch::Tensor current = s;
  for (int64_t k = 0; k < iterations_; ++k) {
    const torch::Tensor nb = Neighbourhood3x3(current);
    const torch::Tensor others = torch::cat({nb.slice(1, 0, 4), nb.slice(1, 5, 9)}, 1);
    current = anchored + (affinity * others).sum(1, /*keepdim=*/true);
  }
  return current.clamp(0.0, 1.0);
}

GuidedUpsamplerImpl::GuidedUpsamplerImpl(int64_t guidance_channels, int64_t fine_channels) {
  const int64_t in = guidance_channels + fine_channels * kNetworkStride * kNetworkStride + 1;
  // 1x1: the folded full-resolution features already hold each 4x4 block, the guidance its context; a 3x3 here
  // costs more than the rest of the refinement together.
  hidden_ = register_module("hidden", ConvBnRelu2d(in, 2 * guidance_channels, 1));
  weights_ = register_module(
      "weights",
      torch::nn::Conv2d(torch::nn::Conv2dOptions(2 * guidance_channels, 9 * kNetworkStride * kNetworkStride, 1)));
}

torch::Tensor GuidedUpsamplerImpl::forward(const torch::Tensor& s, const torch::Tensor& guidance,
                                           const torch::Tensor& fine) {
  const int64_t B = s.size(0), h = s.size(2), w = s.size(3), r = kNetworkStride;
  MVS2_CHECK(fine.size(2) == h * r && fine.size(3) == w * r,
             "GuidedUpsampler: fine features " << fine.sizes() << " are not " << r << "x the depth " << s.sizes());
  const torch::Tensor fine_folded = torch::pixel_unshuffle(fine, r);  // (B, c * r * r, h, w)
  const torch::Tensor logits = weights_->forward(hidden_->forward(torch::cat({guidance, fine_folded, s}, 1)));
  const torch::Tensor mask = torch::softmax(logits.view({B, 9, r, r, h, w}), 1);
  const torch::Tensor nb = Neighbourhood3x3(s).view({B, 9, 1, 1, h, w});
  const torch::Tensor up = (mask * nb).sum(1);  // (B, r, r, h, w): sub-row, sub-column, row, column
  return up.permute({0, 3, 1, 4, 2}).reshape({B, 1, h * r, w * r});
}

}  // namespace network
}  // namespace mvs2
