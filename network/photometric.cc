#include "network/photometric.h"

#include "core/error.h"
#include "network/homography.h"

namespace mvs2 {
namespace network {

torch::Tensor ViewSynthesisL1(const torch::Tensor& images, const torch::Tensor& depth, const torch::Tensor& K,
                              const torch::Tensor& world_to_cam, const torch::Tensor& masks) {
  MVS2_CHECK(images.dim() == 4 && depth.dim() == 4 && images.size(0) == depth.size(0) &&
                 images.size(2) == depth.size(2) && images.size(3) == depth.size(3),
             "ViewSynthesisL1: images " << images.sizes() << " and depth " << depth.sizes() << " do not match");
  const int64_t N = images.size(0);
  torch::Tensor total = torch::zeros({}, images.options());
  int64_t pairs = 0;
  for (int64_t i = 0; i < N; ++i) {
    for (int64_t j = 0; j < N; ++j) {
      if (i == j) continue;
      torch::Tensor R, t, warped, valid;
      RelativePoses(world_to_cam[i], world_to_cam[j].unsqueeze(0), &R, &t);
      WarpWithDepth(images.slice(0, j, j + 1), depth.slice(0, i, i + 1), K.slice(0, i, i + 1), K.slice(0, j, j + 1),
                    R, t, &warped, &valid);
      torch::Tensor mask = valid;  // (1, 1, H, W)
      if (masks.defined()) mask = mask * masks[i][j].view({1, 1, images.size(2), images.size(3)});
      const torch::Tensor error = (images.slice(0, i, i + 1) - warped).abs().mean(1, /*keepdim=*/true);
      total = total + (error * mask).sum() / mask.sum().clamp_min(1.0);
      ++pairs;
    }
  }
  return total / static_cast<double>(pairs);
}

torch::Tensor EdgeAwareSmoothness(const torch::Tensor& depth, const torch::Tensor& images, double alpha) {
  const torch::Tensor d = depth / depth.mean({1, 2, 3}, /*keepdim=*/true).clamp_min(1e-6);
  const torch::Tensor dx = (d.slice(3, 1) - d.slice(3, 0, -1)).abs();
  const torch::Tensor dy = (d.slice(2, 1) - d.slice(2, 0, -1)).abs();
  const torch::Tensor ix = (images.slice(3, 1) - images.slice(3, 0, -1)).abs().mean(1, /*keepdim=*/true);
  const torch::Tensor iy = (images.slice(2, 1) - images.slice(2, 0, -1)).abs().mean(1, /*keepdim=*/true);
  return (torch::exp(-alpha * ix) * dx).mean() + (torch::exp(-alpha * iy) * dy).mean();
}

}  // namespace network
}  // namespace mvs2
