// The MVS2 network as LibTorch modules (paper section 3.1, DESIGN.md "The network").
//
// Included only by network/*.cc and tests: the rest of the project calls network/depth_inference.h.
// Shapes: N views of a group, H x W input size, h x w = H/4 x W/4 (after padding to kNetworkStride),
// D planes, F matching channels, G guidance channels.
#pragma once

#include <torch/nn/module.h>
#include <torch/nn/modules/batchnorm.h>
#include <torch/nn/modules/conv.h>
#include <torch/nn/pimpl.h>

#include <vector>

#include "network/network_options.h"

namespace mvs2 {
namespace network {

// An eval-mode BatchNorm as y = scale * x + shift per channel: (C,) each, from its running statistics.
void FoldBatchNorm(const torch::nn::BatchNorm3dImpl& bn, torch::Tensor* scale, torch::Tensor* shift);

// conv (no bias) + BatchNorm + ReLU, 2D and 3D.
class ConvBnRelu2dImpl : public torch::nn::Module {
 public:
  ConvBnRelu2dImpl(int64_t in, int64_t out, int64_t kernel, int64_t stride = 1);
  torch::Tensor forward(const torch::Tensor& x);  // (B, in, H, W) -> (B, out, H / stride, W / stride)

 private:
  torch::nn::Conv2d conv_{nullptr};
  torch::nn::BatchNorm2d bn_{nullptr};
};
TORCH_MODULE(ConvBnRelu2d);

class ConvBnRelu3dImpl : public torch::nn::Module {
 public:
  ConvBnRelu3dImpl(int64_t in, int64_t out, int64_t stride = 1);
  torch::Tensor forward(const torch::Tensor& x);  // (B, in, D, H, W) -> (B, out, ceil(D / s), ...)
  // Inference only (eval mode, no autograd): forward() to rounding, BatchNorm folded into the conv's weights
  // and bias and the ReLU in place, so only the input and the output are alive (forward() also keeps the conv's
  // and BN's outputs until the ReLU's is made).
  torch::Tensor ForwardFolded(const torch::Tensor& x);

 private:
  torch::nn::Conv3d conv_{nullptr};
  torch::nn::BatchNorm3d bn_{nullptr};
};
TORCH_MODULE(ConvBnRelu3d);

// Transposed 3x3x3 conv with stride 2 (+ BN + ReLU): doubles D, H and W.
class DeconvBnRelu3dImpl : public torch::nn::Module {
 public:
  DeconvBnRelu3dImpl(int64_t in, int64_t out);
  torch::Tensor forward(const torch::Tensor& x);  // (B, in, D, H, W) -> (B, out, 2D, 2H, 2W)
  // Inference only: skip + forward(x) cropped to skip's size, added into skip in place (and returned), with
  // BatchNorm folded as in ConvBnRelu3d::ForwardFolded and the transposed conv computed as an ordinary one
  // (oneDNN's) and an interleave: to rounding, in a fraction of forward()'s time and memory, and without the
  // upsampled level in memory when skip is exactly twice x's size.
  torch::Tensor ForwardFoldedInto(const torch::Tensor& x, torch::Tensor skip);

 private:
  torch::nn::ConvTranspose3d conv_{nullptr};
  torch::nn::BatchNorm3d bn_{nullptr};
};
TORCH_MODULE(DeconvBnRelu3d);

struct Features {
  torch::Tensor matching;  // (N, F, h, w): warped onto the planes
  torch::Tensor guidance;  // (N, G, h, w): SPN affinities and upsampling weights
  torch::Tensor fine;      // (N, base_channels, H, W): full-resolution image features for the upsampling
};

// Shared 2D extractor: four scales (1, 1/2, 1/4, 1/8), the 1/8 level fed back into 1/4 (FPN-style), heads for
// the matching and the guidance features.
class FeatureNetImpl : public torch::nn::Module {
 public:
  explicit FeatureNetImpl(const NetworkOptions& options);
  // images: (N, 3, H, W), normalised per image, H and W multiples of kNetworkStride.
  Features forward(const torch::Tensor& images);

 private:
  ConvBnRelu2d conv0a_{nullptr}, conv0b_{nullptr}, conv1a_{nullptr}, conv1b_{nullptr};
  ConvBnRelu2d conv2a_{nullptr}, conv2b_{nullptr}, conv3a_{nullptr}, conv3b_{nullptr};
  torch::nn::Conv2d lateral3_{nullptr};
  ConvBnRelu2d fuse_{nullptr};
  torch::nn::Conv2d matching_head_{nullptr};
  ConvBnRelu2d guidance_a_{nullptr};
  torch::nn::Conv2d guidance_b_{nullptr};
};
TORCH_MODULE(FeatureNet);

// The U-Net's first layer over the paper's cost volume, the concatenation [variance, reference features
// repeated over D, seen fraction]: a 3x3x3 conv + BN + ReLU. The reference features are the same on every
// plane, so their share of the conv is computed exactly with three 2D convs (one per kernel depth, the border
// planes missing the slice that falls into the zero padding) instead of over a D-times repeated volume: the
// same function at about half the cost of this layer, and no repeated copy in memory.
class CostInputConvImpl : public torch::nn::Module {
 public:
  // reference_features false: the conv sees [variance, seen] only (NetworkOptions::reference_features).
  CostInputConvImpl(int64_t feature_channels, int64_t out_channels, bool reference_features = true);
  // volume: (B, F + 1, D, h, w) variance and seen fraction; ref: (B, F, h, w). Returns (B, out, D, h, w).
  torch::Tensor forward(const torch::Tensor& volume, const torch::Tensor& ref);
  // The same conv on an explicit (B, 2F + 1, D, h, w) concatenation [variance, repeated ref, seen] (tests).
  torch::Tensor ForwardConcatenated(const torch::Tensor& concatenated);
  // Inference only, as ConvBnRelu3d::ForwardFolded; takes the volume and releases it once the conv has read
  // it, so that its memory is free for the next layers.
  torch::Tensor ForwardFolded(torch::Tensor volume, const torch::Tensor& ref);

 private:
  torch::Tensor PreActivation(const torch::Tensor& volume, const torch::Tensor& ref);
  // Adds the reference's share of the conv, with weights ref_weight (out, F, 3, 3, 3), to out (B, out, D, h, w).
  void AddReferenceShare(const torch::Tensor& ref, const torch::Tensor& ref_weight, torch::Tensor* out) const;

  int64_t feature_channels_;
  torch::nn::Conv3d volume_conv_{nullptr};  // over [variance, seen]
  bool reference_features_;
  torch::Tensor ref_weight_;  // (out, F, 3, 3, 3): the conv's weights for the reference channels (if used)
  torch::nn::BatchNorm3d bn_{nullptr};
};
TORCH_MODULE(CostInputConv);

// 3D U-Net over the cost volume: four scales (c, 2c, 4c, 8c channels; D, H, W halved per scale), BN + ReLU
// after every conv, skip connections added at equal scales; any D, h, w (upsampled levels are cropped to the
// skip's size).
class CostRegularizerImpl : public torch::nn::Module {
 public:
  CostRegularizerImpl(int64_t feature_channels, int64_t base_channels, bool reference_features = true);
  // volume: (B, F + 1, D, h, w) from BuildCostVolume; ref: (B, F, h, w). Returns logits (B, D, h, w).
  torch::Tensor forward(const torch::Tensor& volume, const torch::Tensor& ref);
  // Inference only (eval mode, no autograd): forward()'s logits to rounding at about half its peak memory.
  // BatchNorm is folded into every conv, ReLUs and skip additions are in place, every level is released as
  // soon as nothing reads it, and the volume (taken by value: move it in) once the first layer has read it.
  torch::Tensor ForwardInference(torch::Tensor volume, const torch::Tensor& ref);

 private:
  CostInputConv conv0_{nullptr};
  ConvBnRelu3d conv1_{nullptr}, conv2_{nullptr}, conv3_{nullptr};
  ConvBnRelu3d conv4_{nullptr}, conv5_{nullptr}, conv6_{nullptr};
  DeconvBnRelu3d up7_{nullptr}, up9_{nullptr}, up11_{nullptr};
  torch::nn::Conv3d logits_{nullptr};
};
TORCH_MODULE(CostRegularizer);

// Convolutional spatial propagation (CSPN-style SPN): 8-neighbour affinities from the guidance features,
// normalised so that the propagation is stable; s_{k+1} = c * s_0 + sum_n a_n * s_k(n), c = 1 - sum_n a_n.
class SpnRefinementImpl : public torch::nn::Module {
 public:
  SpnRefinementImpl(int64_t guidance_channels, int64_t iterations);
  // s, confidence: (B, 1, h, w) plane coordinate and confidence; guidance (B, G, h, w). Returns (B, 1, h, w)
  // clamped to [0, 1].
  torch::Tensor forward(const torch::Tensor& s, const torch::Tensor& confidence, const torch::Tensor& guidance);

 private:
  int64_t iterations_;
  ConvBnRelu2d hidden_{nullptr};
  torch::nn::Conv2d affinity_{nullptr};
};
TORCH_MODULE(SpnRefinement);

// Learned convex upsampling by kNetworkStride (as in RAFT): every full-resolution pixel is a softmax-weighted
// combination of its 3x3 coarse neighbours, the weights predicted from the guidance and the full-resolution
// image features, so edges follow the image and values never leave the neighbours' range.
class GuidedUpsamplerImpl : public torch::nn::Module {
 public:
  GuidedUpsamplerImpl(int64_t guidance_channels, int64_t fine_channels);
  // s: (B, 1, h, w); guidance: (B, G, h, w); fine: (B, fine_channels, 4h, 4w). Returns (B, 1, 4h, 4w).
  torch::Tensor forward(const torch::Tensor& s, const torch::Tensor& guidance, const torch::Tensor& fine);

 private:
  ConvBnRelu2d hidden_{nullptr};
  torch::nn::Conv2d weights_{nullptr};
};
TORCH_MODULE(GuidedUpsampler);

// The variance part of the paper's cost volume (the reference's own features join it in CostInputConv;
// variance alone is clearly worse).
//   ref: (F, h, w); warped: (S, F, D, h, w), zero where invalid; valid: (S, D, h, w).
// The variance at each voxel is over the reference and the sources that see it (a validity count, so views
// that do not see a voxel do not pull the variance down). Returns (1, F + 1, D, h, w): the variance and the
// fraction of sources that see the voxel.
torch::Tensor BuildCostVolume(const torch::Tensor& ref, const torch::Tensor& warped, const torch::Tensor& valid);

struct NetworkInput {
  torch::Tensor images;        // (N, 3, H, W) RGB in [0, 1]
  torch::Tensor K;             // (N, 3, 3) intrinsics at H x W, pixel-corner convention
  torch::Tensor world_to_cam;  // (N, 4, 4)
  torch::Tensor depth_min;     // (N,)
  torch::Tensor depth_max;     // (N,)
};

struct NetworkOutput {
  torch::Tensor depth;          // (N, 1, H, W) final depth at the input resolution
  torch::Tensor confidence;     // (N, 1, H, W) probability mass around the estimate
  torch::Tensor coarse_depth;   // (N, 1, h, w) soft-argmin depth before refinement
  torch::Tensor refined_depth;  // (N, 1, h, w) after the SPN, before upsampling
};

// Wall time of each stage, summed over the references of a forward pass.
struct StageTimings {
  double features_s = 0.0;        // 2D extractor, once per view
  double warping_s = 0.0;         // plane-sweep warp and cost volume
  double regularization_s = 0.0;  // 3D U-Net, softmax, soft-argmin, confidence
  double refinement_s = 0.0;      // SPN and upsampling
};

// One reference view and its sources, with features from MVS2NetImpl::ExtractFeatures (scene inference caches
// them per view, so a view's features serve every reference that uses it).
struct ReferenceInput {
  Features ref;                            // batch 1: the reference's features (padded feature size h x w)
  std::vector<torch::Tensor> src_matching;  // matching features of the sources, each (S_k, F, h_k, w_k); the
                                            // sizes may differ between entries (images of different sizes)
  torch::Tensor K_ref;                     // (3, 3) intrinsics at the reference input size H x W
  torch::Tensor K_src;                     // (S, 3, 3) at each source's input size, S = sum of S_k
  torch::Tensor world_to_ref;              // (4, 4)
  torch::Tensor world_to_src;              // (S, 4, 4)
  torch::Tensor depth_min, depth_max;      // (1,) the reference's depth range
  int64_t height = 0, width = 0;           // H x W: the reference image before padding
};

struct ReferenceOutput {
  torch::Tensor depth;          // (1, 1, H, W)
  torch::Tensor confidence;     // (1, 1, H, W)
  torch::Tensor coarse_depth;   // (1, 1, h, w)
  torch::Tensor refined_depth;  // (1, 1, h, w)
};

// The symmetric network: a group of N views gives N depth maps, every view the reference once with the same
// weights; features are computed once per view and reused by every reference.
class MVS2NetImpl : public torch::nn::Module {
 public:
  explicit MVS2NetImpl(const NetworkOptions& options);
  NetworkOutput forward(const NetworkInput& input, StageTimings* timings = nullptr);

  // Features of images (N, 3, H, W) in [0, 1], padded (bottom/right, replicate) to kNetworkStride inside.
  Features ExtractFeatures(const torch::Tensor& images, StageTimings* timings = nullptr);
  // Depth of one reference from cached features. plane_chunk > 0 warps and aggregates that many planes at a
  // time into the cost volume (bounded memory for large images; the result equals the unchunked one, the
  // 3D U-Net still sees all D planes); 0 = all planes at once.
  ReferenceOutput ForwardReference(const ReferenceInput& input, int64_t plane_chunk = 0,
                                   StageTimings* timings = nullptr);

  const NetworkOptions& options() const { return options_; }

 private:
  NetworkOptions options_;
  FeatureNet features_{nullptr};
  CostRegularizer regularizer_{nullptr};
  SpnRefinement spn_{nullptr};
  GuidedUpsampler upsampler_{nullptr};
};
TORCH_MODULE(MVS2Net);

// Checks the shapes and values of an input (finite, positive depth ranges, N >= 2); throws naming the field.
void CheckNetworkInput(const NetworkInput& input);

}  // namespace network
}  // namespace mvs2
