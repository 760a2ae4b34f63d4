#include <torch/nn/functional/upsampling.h>

#include "network/model.h"

namespace mvs2 {
namespace network {

namespace nn = torch::nn;

FeatureNetImpl::FeatureNetImpl(const NetworkOptions& options) {
  const int64_t c0 = options.base_channels, c1 = 2 * c0, c2 = 4 * c0, c3 = 8 * c0;
  conv0a_ = register_module("conv0a", ConvBnRelu2d(3, c0, 3));
  conv0b_ = register_module("conv0b", ConvBnRelu2d(c0, c0, 3));
  conv1a_ = register_module("conv1a", ConvBnRelu2d(c0, c1, 5, 2));
  conv1b_ = register_module("conv1b", ConvBnRelu2d(c1, c1, 3));
  conv2a_ = register_module("conv2a", ConvBnRelu2d(c1, c2, 5, 2));
  conv2b_ = register_module("conv2b", ConvBnRelu2d(c2, c2, 3));
  conv3a_ = register_module("conv3a", ConvBnRelu2d(c2, c3, 5, 2));
  conv3b_ = register_module("conv3b", ConvBnRelu2d(c3, c3, 3));
  lateral3_ = register_module("lateral3", nn::Conv2d(nn::Conv2dOptions(c3, c2, 1)));
  fuse_ = register_module("fuse", ConvBnRelu2d(c2, c2, 3));
  matching_head_ =
      register_module("matching_head", nn::Conv2d(nn::Conv2dOptions(c2, options.feature_channels, 3).padding(1)));
  guidance_a_ = register_module("guidance_a", ConvBnRelu2d(c2, options.guidance_channels, 3));
  guidance_b_ = register_module(
      "guidance_b",
      nn::Conv2d(nn::Conv2dOptions(options.guidance_channels, options.guidance_channels, 3).padding(1)));
}

Features FeatureNetImpl::forward(const torch::Tensor& images) {
  const torch::Tensor x0 = conv0b_->forward(conv0a_->forward(images));  // (N, c0, H, W)
  const torch::Tensor x1 = conv1b_->forward(conv1a_->forward(x0));      // (N, c1, H/2, W/2)
  const torch::Tensor x2 = conv2b_->forward(conv2a_->forward(x1));      // (N, c2, H/4, W/4)
  const torch::Tensor x3 = conv3b_->forward(conv3a_->forward(x2));      // (N, c3, ceil(H/8), ceil(W/8))
  namespace F = nn::functional;
  const torch::Tensor coarse = F::interpolate(lateral3_->forward(x3), F::InterpolateFuncOptions()
                                                                          .size(std::vector<int64_t>{
                                                                              x2.size(2), x2.size(3)})
                                                                          .mode(torch::kBilinear)
                                                                          .align_corners(false));
  const torch::Tensor fused = fuse_->forward(x2 + coarse);
  Features features;
  features.matching = matching_head_->forward(fused);
  features.guidance = guidance_b_->forward(guidance_a_->forward(fused));
  features.fine = x0;
  return features;
}

}  // namespace network
}  // namespace mvs2
