#include <cmath>

#include <torch/nn/functional/conv.h>

#include "core/error.h"
#include "network/model.h"

namespace mvs2 {
namespace network {
namespace {

// The upsampled level cropped to the skip's size (odd sizes round up on the way down).
torch::Tensor AddSkip(const torch::Tensor& up, const torch::Tensor& skip) {
  return up.slice(2, 0, skip.size(2)).slice(3, 0, skip.size(3)).slice(4, 0, skip.size(4)) + skip;
}

}  // namespace

CostInputConvImpl::CostInputConvImpl(int64_t feature_channels, int64_t out_channels, bool reference_features)
    : feature_channels_(feature_channels), reference_features_(reference_features) {
  volume_conv_ = register_module(
      "volume_conv",
      torch::nn::Conv3d(torch::nn::Conv3dOptions(feature_channels + 1, out_channels, 3).padding(1).bias(false)));
  if (reference_features_) {
    ref_weight_ = register_parameter("ref_weight", torch::empty({out_channels, feature_channels, 3, 3, 3}));
  }
  bn_ = register_module("bn", torch::nn::BatchNorm3d(out_channels));
  // One uniform initialisation for both parts, as for a single conv over all its input channels.
  const int64_t in_channels = (reference_features_ ? 2 * feature_channels : feature_channels) + 1;
  const double bound = 1.0 / std::sqrt(static_cast<double>(in_channels * 27));
  torch::NoGradGuard no_grad;
  volume_conv_->weight.uniform_(-bound, bound);
  if (reference_features_) ref_weight_.uniform_(-bound, bound);
}

void CostInputConvImpl::AddReferenceShare(const torch::Tensor& ref, const torch::Tensor& ref_weight,
                                          torch::Tensor* out) const {
  namespace F = torch::nn::functional;
  const int64_t D = out->size(2);
  // Output plane d sees input planes d - 1, d, d + 1 through kernel depths 0, 1, 2; the reference is the same
  // on every plane, so its share is the sum of one 2D conv per kernel depth, less the slice that reads the
  // zero padding on the first and the last plane.
  std::vector<torch::Tensor> per_depth;
  for (int64_t k = 0; k < 3; ++k) {
    per_depth.push_back(F::conv2d(ref, ref_weight.select(2, k), F::Conv2dFuncOptions().padding(1)));
  }
  out->add_((per_depth[0] + per_depth[1] + per_depth[2]).unsqueeze(2));  // (B, out, h, w) on every plane
  out->select(2, 0).sub_(per_depth[0]);
  out->select(2, D - 1).sub_(per_depth[2]);
}

torch::Tensor CostInputConvImpl::PreActivation(const torch::Tensor& volume, const torch::Tensor& ref) {
  torch::Tensor out = volume_conv_->forward(volume);
  if (reference_features_) AddReferenceShare(ref, ref_weight_, &out);
  return out;
}

torch::Tensor CostInputConvImpl::forward(const torch::Tensor& volume, const torch::Tensor& ref) {
  return torch::relu(bn_->forward(PreActivation(volume, ref)));
}

torch::Tensor CostInputConvImpl::ForwardFolded(torch::Tensor volume, const torch::Tensor& ref) {
  namespace F = torch::nn::functional;
  torch::Tensor scale, shift;
  FoldBatchNorm(*bn_, &scale, &shift);
  const torch::Tensor s = scale.view({-1, 1, 1, 1, 1});
  torch::Tensor out = F::conv3d(volume, volume_conv_->weight * s, F::Conv3dFuncOptions().bias(shift).padding(1));
  volume = torch::Tensor();
  // As PreActivation, with the reference's weights scaled as well.
  if (reference_features_) AddReferenceShare(ref, ref_weight_ * s, &out);
  return out.relu_();
}

torch::Tensor CostInputConvImpl::ForwardConcatenated(const torch::Tensor& concatenated) {
  namespace F = torch::nn::functional;
  const int64_t f = feature_channels_;
  const torch::Tensor& w = volume_conv_->weight;
  if (!reference_features_) {
    // [variance, repeated ref, seen]: the reference channels are ignored.
    const torch::Tensor no_ref = torch::cat({concatenated.slice(1, 0, f), concatenated.slice(1, 2 * f, 2 * f + 1)}, 1);
    return torch::relu(bn_->forward(F::conv3d(no_ref, w, F::Conv3dFuncOptions().padding(1))));
  }
  const torch::Tensor weight = torch::cat({w.slice(1, 0, f), ref_weight_, w.slice(1, f, f + 1)}, 1);
  return torch::relu(bn_->forward(F::conv3d(concatenated, weight, F::Conv3dFuncOptions().padding(1))));
}

CostRegularizerImpl::CostRegularizerImpl(int64_t feature_channels, int64_t base_channels,
                                         bool reference_features) {
  const int64_t c = base_channels;
  conv0_ = register_module("conv0", CostInputConv(feature_channels, c, reference_features));
  conv1_ = register_module("conv1", ConvBnRelu3d(c, 2 * c, 2));
  conv2_ = register_module("conv2", ConvBnRelu3d(2 * c, 2 * c));
  conv3_ = register_module("conv3", ConvBnRelu3d(2 * c, 4 * c, 2));
  conv4_ = register_module("conv4", ConvBnRelu3d(4 * c, 4 * c));
  conv5_ = register_module("conv5", ConvBnRelu3d(4 * c, 8 * c, 2));
  conv6_ = register_module("conv6", ConvBnRelu3d(8 * c, 8 * c));
  up7_ = register_module("up7", DeconvBnRelu3d(8 * c, 4 * c));
  up9_ = register_module("up9", DeconvBnRelu3d(4 * c, 2 * c));
  up11_ = register_module("up11", DeconvBnRelu3d(2 * c, c));
  logits_ = register_module("logits", torch::nn::Conv3d(torch::nn::Conv3dOptions(c, 1, 3).padding(1)));
}

torch::Tensor CostRegularizerImpl::forward(const torch::Tensor& volume, const torch::Tensor& ref) {
  const torch::Tensor x0 = conv0_->forward(volume, ref);
  const torch::Tensor x2 = conv2_->forward(conv1_->forward(x0));
  const torch::Tensor x4 = conv4_->forward(conv3_->forward(x2));
  const torch::Tensor x6 = conv6_->forward(conv5_->forward(x4));
  torch::Tensor x = AddSkip(up7_->forward(x6), x4);
  x = AddSkip(up9_->forward(x), x2);
  x = AddSkip(up11_->forward(x), x0);
  return logits_->forward(x).squeeze(1);
}

torch::Tensor CostRegularizerImpl::ForwardInference(torch::Tensor volume, const torch::Tensor& ref) {
  MVS2_CHECK(!is_training() && !torch::GradMode::is_enabled(),
             "CostRegularizer::ForwardInference: only in eval mode without autograd");
  // Each skip is added into in place by the level above it (its last reader).
  torch::Tensor x0 = conv0_->ForwardFolded(std::move(volume), ref);
  torch::Tensor x2 = conv2_->ForwardFolded(conv1_->ForwardFolded(x0));
  torch::Tensor x4 = conv4_->ForwardFolded(conv3_->ForwardFolded(x2));
  torch::Tensor x = conv6_->ForwardFolded(conv5_->ForwardFolded(x4));
  x = up7_->ForwardFoldedInto(x, std::move(x4));
  x = up9_->ForwardFoldedInto(x, std::move(x2));
  x = up11_->ForwardFoldedInto(x, std::move(x0));
  return logits_->forward(x).squeeze(1);
}

}  // namespace network
}  // namespace mvs2
