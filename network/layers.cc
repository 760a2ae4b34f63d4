// Conv + BN + ReLU blocks shared by the modules of model.h.
#include <torch/nn/functional/activation.h>
#include <torch/nn/functional/conv.h>
#include <torch/nn/functional/padding.h>

#include "core/error.h"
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

void FoldBatchNorm(const torch::nn::BatchNorm3dImpl& bn, torch::Tensor* scale, torch::Tensor* shift) {
  MVS2_CHECK(!bn.is_training() && bn.running_mean.defined() && bn.running_var.defined(),
             "FoldBatchNorm: needs an eval-mode BatchNorm with running statistics");
  *scale = torch::rsqrt(bn.running_var + bn.options.eps());
  if (bn.weight.defined()) *scale = *scale * bn.weight;
  *shift = -bn.running_mean * *scale;
  if (bn.bias.defined()) *shift = *shift + bn.bias;
}

torch::Tensor ConvBnRelu3dImpl::ForwardFolded(const torch::Tensor& x) {
  torch::Tensor scale, shift;
  FoldBatchNorm(*bn_, &scale, &shift);
  const torch::Tensor weight = conv_->weight * scale.view({-1, 1, 1, 1, 1});
  namespace F = torch::nn::functional;
  return F::conv3d(x, weight, F::Conv3dFuncOptions().bias(shift).stride(conv_->options.stride()).padding(1)).relu_();
}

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

torch::Tensor DeconvBnRelu3dImpl::ForwardFoldedInto(const torch::Tensor& x, torch::Tensor skip) {
  namespace F = torch::nn::functional;
  // The transposed conv (stride 2, padding 1, output padding 1, kernel 3) as one ordinary conv at the input's
  // resolution and a 2x2x2 interleave. Along each axis, output 2j takes tap 1 of input j, and output 2j + 1
  // takes tap 2 of input j and tap 0 of input j + 1 (zero past the end). So a 2x2x2 kernel over inputs (j, j + 1)
  // per axis gives all eight output parities as eight channel groups; its taps are the transposed kernel's
  // (parity 0: [1, none]; parity 1: [2, 0]). LibTorch 1.13 runs transposed 3D convs without oneDNN, through a
  // column buffer of 27 x out x input voxels (1.2 GB for the last level at 1600x1200), several times slower.
  torch::Tensor scale, shift;
  FoldBatchNorm(*bn_, &scale, &shift);
  const torch::Tensor& w = conv_->weight;  // (in, out, 3, 3, 3)
  const int64_t in = w.size(0), out = w.size(1);
  constexpr int kTap[2][2] = {{1, -1}, {2, 0}};  // [parity][tap] -> kernel index, -1 = none
  torch::Tensor g = torch::zeros({out, 2, 2, 2, in, 2, 2, 2}, w.options());
  const torch::Tensor scaled = (w * scale.view({1, -1, 1, 1, 1})).permute({1, 0, 2, 3, 4});  // (out, in, 3, 3, 3)
  for (int pd = 0; pd < 2; ++pd)
    for (int ph = 0; ph < 2; ++ph)
      for (int pw = 0; pw < 2; ++pw)
        for (int td = 0; td < 2; ++td)
          for (int th = 0; th < 2; ++th)
            for (int tw = 0; tw < 2; ++tw) {
              const int kd = kTap[pd][td], kh = kTap[ph][th], kw = kTap[pw][tw];
              if (kd < 0 || kh < 0 || kw < 0) continue;
              g.select(1, pd).select(1, ph).select(1, pw).select(2, td).select(2, th).select(2, tw).copy_(
                  scaled.select(2, kd).select(2, kh).select(2, kw));
            }
  const torch::Tensor bias = shift.repeat_interleave(8);
  const torch::Tensor padded = F::pad(x, F::PadFuncOptions({0, 1, 0, 1, 0, 1}));
  torch::Tensor y = F::conv3d(padded, g.view({8 * out, in, 2, 2, 2}), F::Conv3dFuncOptions().bias(bias)).relu_();
  const int64_t B = x.size(0), D = x.size(2), H = x.size(3), W = x.size(4);
  // (B, out, pd, ph, pw, D, H, W) -> (B, out, D, pd, H, ph, W, pw), i.e. (B, out, 2D, 2H, 2W) interleaved.
  const torch::Tensor up = y.view({B, out, 2, 2, 2, D, H, W}).permute({0, 1, 5, 2, 6, 3, 7, 4});
  if (skip.is_contiguous() && skip.size(2) == 2 * D && skip.size(3) == 2 * H && skip.size(4) == 2 * W) {
    // Added straight into the skip through the interleaved view: no upsampled copy.
    skip.view({B, out, D, 2, H, 2, W, 2}).add_(up);
    return skip;
  }
  const torch::Tensor full = up.reshape({B, out, 2 * D, 2 * H, 2 * W});
  return skip.add_(full.slice(2, 0, skip.size(2)).slice(3, 0, skip.size(3)).slice(4, 0, skip.size(4)));
}

}  // namespace network
}  // namespace mvs2
