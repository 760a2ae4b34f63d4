// Conv + BN + ReLU blocks shared by the modules of model.h.
#include <torch/nn/functional/activation.h>

#include "network/model.h"

namespace mvs2 {
namespace network {

namespace nn = torch::nn;

ConvBnRelu2dImpl::ConvBnRelu2dImpl(int64_t in, int64_t out, int64_t kernel, int64_t stride) {
  conv_ = register_module(
      "conv", nn::Conv2d(nn::Conv2dOptions(in, out, kernel).stride(stride).padding(kernel / 2).bias(false)));
  bn_ = register_module("bn", nn::BatchNorm2d(out));
}

torch::Tensor ConvBnRelu2dImpl::forward(const torch::Tensor& x) { return torch::relu(bn_->forward(conv_->forward(x))); }

ConvBnRelu3dImpl::ConvBnRelu3dImpl(int64_t in, int64_t out, int64_t stride) {
  conv_ = register_module("conv", nn::Conv3d(nn::Conv3dOptions(in, out, 3).stride(stride).padding(1).bias(false)));
  bn_ = register_module("bn", nn::BatchNorm3d(out));
}

torch::Tensor ConvBnRelu3dImpl::forward(const torch::Tensor& x) { return torch::relu(bn_->forward(conv_->forward(x))); }

DeconvBnRelu3dImpl::DeconvBnRelu3dImpl(int64_t in, int64_t out) {
  conv_ = register_module("conv", nn::ConvTranspose3d(nn::ConvTranspose3dOptions(in, out, 3)
                                                          .stride(2)
                                                          .padding(1)
                                                          .output_padding(1)
                                                          .bias(false)));
  bn_ = register_module("bn", nn::BatchNorm3d(out));
}

torch::Tensor DeconvBnRelu3dImpl::forward(const torch::Tensor& x) {
  return torch::relu(bn_->forward(conv_->forward(x)));
}

}  // namespace network
}  // namespace mvs2
