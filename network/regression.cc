#include "network/regression.h"

#include <torch/nn/functional/padding.h>
#include <torch/nn/functional/pooling.h>

#include "core/error.h"

namespace mvs2 {
namespace network {
namespace {

torch::Tensor AsColumn(const torch::Tensor& v, int64_t dims) {
  std::vector<int64_t> shape(static_cast<size_t>(dims), 1);
  shape[0] = v.size(0);
  return v.reshape(shape);
}

}  // namespace

torch::Tensor PlaneDepths(const torch::Tensor& depth_min, const torch::Tensor& depth_max, int64_t num_depths,
                          bool inverse_depth) {
  MVS2_CHECK(num_depths >= 2, "PlaneDepths: need at least 2 planes, got " << num_depths);
  MVS2_CHECK(depth_min.dim() == 1 && depth_max.sizes() == depth_min.sizes(),
             "PlaneDepths: depth_min " << depth_min.sizes() << " and depth_max " << depth_max.sizes()
                                       << " must be (B,)");
  const torch::Tensor s = torch::linspace(0.0, 1.0, num_depths, depth_min.options()).unsqueeze(0);
  return ToDepth(s, depth_min, depth_max, inverse_depth);
}

torch::Tensor ToDepth(const torch::Tensor& s, const torch::Tensor& depth_min, const torch::Tensor& depth_max,
                      bool inverse_depth) {
  const torch::Tensor lo = AsColumn(depth_min, s.dim());
  const torch::Tensor hi = AsColumn(depth_max, s.dim());
  if (!inverse_depth) return lo + s * (hi - lo);
  return 1.0 / (1.0 / lo + s * (1.0 / hi - 1.0 / lo));
}

torch::Tensor FromDepth(const torch::Tensor& depth, const torch::Tensor& depth_min, const torch::Tensor& depth_max,
                        bool inverse_depth) {
  const torch::Tensor lo = AsColumn(depth_min, depth.dim());
  const torch::Tensor hi = AsColumn(depth_max, depth.dim());
  if (!inverse_depth) return (depth - lo) / (hi - lo);
  return (1.0 / depth - 1.0 / lo) / (1.0 / hi - 1.0 / lo);
}

torch::Tensor SoftArgmin(const torch::Tensor& prob) {
  MVS2_CHECK(prob.dim() == 4, "SoftArgmin: prob must be (B, D, H, W), got " << prob.sizes());
  const int64_t D = prob.size(1);
  const torch::Tensor s = torch::linspace(0.0, 1.0, D, prob.options()).view({1, D, 1, 1});
  return (prob * s).sum(1, /*keepdim=*/true);
}

torch::Tensor ProbabilityMassAround(const torch::Tensor& prob, const torch::Tensor& s) {
  MVS2_CHECK(prob.dim() == 4, "ProbabilityMassAround: prob must be (B, D, H, W), got " << prob.sizes());
  const int64_t D = prob.size(1);
  namespace F = torch::nn::functional;
  // Window k-1 .. k+2 for every k: pad one plane before and two after, then a sum over 4 planes.
  const torch::Tensor padded = F::pad(prob.unsqueeze(1), F::PadFuncOptions({0, 0, 0, 0, 1, 2}));
  const torch::Tensor mass =
      F::avg_pool3d(padded, F::AvgPool3dFuncOptions({4, 1, 1}).stride({1, 1, 1})).squeeze(1) * 4.0;
  const torch::Tensor index = (s * (D - 1)).floor().clamp(0, D - 1).to(torch::kLong);
  return mass.gather(1, index).clamp(0.0, 1.0);
}

}  // namespace network
}  // namespace mvs2
