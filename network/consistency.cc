#include "network/consistency.h"

#include <cmath>

#include <torch/nn/functional/vision.h>

#include "core/error.h"
#include "network/homography.h"

namespace mvs2 {
namespace network {
namespace {

namespace F = torch::nn::functional;

torch::Tensor Sample(const torch::Tensor& map, const torch::Tensor& grid, bool bilinear) {
  F::GridSampleFuncOptions options;
  options.padding_mode(torch::kZeros).align_corners(false);
  if (bilinear) {
    options.mode(torch::kBilinear);
  } else {
    options.mode(torch::kNearest);
  }
  return F::grid_sample(map, grid, options);
}

}  // namespace

ConsistencyResult CrossViewConsistency(const torch::Tensor& depth, const torch::Tensor& K,
                                       const torch::Tensor& world_to_cam, const ConsistencyOptions& options,
                                       const torch::Tensor& pairs) {
  options.Check();
  MVS2_CHECK(depth.dim() == 4 && depth.size(1) == 1, "CrossViewConsistency: depth must be (N, 1, H, W), got "
                                                         << depth.sizes());
  const int64_t N = depth.size(0), H = depth.size(2), W = depth.size(3);
  MVS2_CHECK(K.sizes() == c10::IntArrayRef({N, 3, 3}), "CrossViewConsistency: K must be (N, 3, 3), got " << K.sizes());
  MVS2_CHECK(world_to_cam.sizes() == c10::IntArrayRef({N, 4, 4}),
             "CrossViewConsistency: world_to_cam must be (N, 4, 4), got " << world_to_cam.sizes());
  MVS2_CHECK(!pairs.defined() || pairs.sizes() == c10::IntArrayRef({N, N}),
             "CrossViewConsistency: pairs must be (N, N), got " << pairs.sizes());
  const torch::Tensor pair_mask = pairs.defined() ? pairs.to(torch::kCPU, torch::kFloat) : torch::ones({N, N});
  const torch::Tensor has_depth = (depth > 0).to(depth.scalar_type());  // (N, 1, H, W)

  ConsistencyResult result;
  std::vector<torch::Tensor> reprojected_rows, relative_rows, pixel_rows, consistent_rows;
  for (int64_t i = 0; i < N; ++i) {
    std::vector<torch::Tensor> reprojected, relative, pixel, consistent;
    for (int64_t j = 0; j < N; ++j) {
      const torch::Tensor zeros = torch::zeros({H, W}, depth.options());
      if (j == i || pair_mask[i][j].item<float>() == 0.0f) {
        reprojected.push_back(zeros);
        relative.push_back(zeros);
        pixel.push_back(zeros);
        consistent.push_back(zeros);
        continue;
      }
      // i -> j: where each pixel of i lands in j, at which depth.
      torch::Tensor R_ij, t_ij, R_ji, t_ji;
      RelativePoses(world_to_cam[i], world_to_cam[j].unsqueeze(0), &R_ij, &t_ij);
      RelativePoses(world_to_cam[j], world_to_cam[i].unsqueeze(0), &R_ji, &t_ji);
      const torch::Tensor D_i = depth.slice(0, i, i + 1);  // (1, 1, H, W)
      const Projection forward = ProjectToSource(K.slice(0, i, i + 1), K.slice(0, j, j + 1), R_ij, t_ij, D_i, W, H);
      // In view where the pixel falls in j's image at all; near the border the bilinear mode also needs its
      // whole footprint, which `seen` below checks.
      const torch::Tensor px = forward.pixels.select(-1, 0), py = forward.pixels.select(-1, 1);
      const torch::Tensor in_view = ((forward.depth > 1e-6) & (px >= 0) & (px < W) & (py >= 0) & (py < H))
                                        .to(depth.scalar_type());  // (1, 1, H, W)
      const torch::Tensor grid = PixelsToGrid(forward.pixels, in_view, W, H).squeeze(1);  // (1, H, W, 2)
      // D_j read there; its own validity read the same way, so holes and borders do not mix into the depth.
      const torch::Tensor D_j = Sample(depth.slice(0, j, j + 1), grid, options.bilinear);
      const torch::Tensor seen = Sample(has_depth.slice(0, j, j + 1), grid, options.bilinear) > 0.999;
      // Back-project the point of D_j and bring it into i.
      const torch::Tensor p_j = forward.pixels.squeeze(1);  // (1, H, W, 2)
      const torch::Tensor homogeneous = torch::cat({p_j, torch::ones({1, H, W, 1}, depth.options())}, -1);
      const torch::Tensor ray_j = torch::matmul(homogeneous, torch::inverse(K[j]).t());      // (1, H, W, 3)
      const torch::Tensor X_j = ray_j * D_j.squeeze(1).unsqueeze(-1);
      const torch::Tensor X_i = torch::matmul(X_j, R_ji[0].t()) + t_ji[0];                 // (1, H, W, 3)
      const torch::Tensor z = X_i.select(-1, 2);
      const torch::Tensor z_safe = z.clamp_min(1e-6);
      const torch::Tensor x_i = torch::matmul(X_i, K[i].t());
      const torch::Tensor back = torch::stack({x_i.select(-1, 0) / z_safe, x_i.select(-1, 1) / z_safe}, -1);
      const torch::Tensor own = ProjectToSource(K.slice(0, i, i + 1), K.slice(0, i, i + 1),
                                                torch::eye(3, depth.options()).unsqueeze(0),
                                                torch::zeros({1, 3}, depth.options()), torch::ones_like(D_i), W, H)
                                    .pixels.squeeze(1);  // pixel centres of i, (1, H, W, 2)
      const torch::Tensor ok = (in_view.squeeze(1) > 0) & seen.squeeze(1) & (z > 1e-6) &
                               (D_i.squeeze(1) > 0);  // (1, H, W)
      const torch::Tensor okf = ok.to(depth.scalar_type());
      const torch::Tensor d_i = D_i.squeeze(1);
      const torch::Tensor rel = (d_i - z).abs() / d_i.clamp_min(1e-6) * okf;
      const torch::Tensor pix = (back - own).norm(2, -1) * okf;
      torch::Tensor good = ok & (rel <= options.depth_tau);
      if (options.pixel_tau > 0.0) good = good & (pix <= options.pixel_tau);
      if (options.min_triangulation_angle_deg > 0.0) {
        // The point of D_i in i's frame, seen from i's centre (the origin) and from j's (t_ji: x_j = 0 lands
        // there); the angle between the two rays must reach the minimum.
        const torch::Tensor own_h = torch::cat({own, torch::ones({1, H, W, 1}, depth.options())}, -1);
        const torch::Tensor X = torch::matmul(own_h, torch::inverse(K[i]).t()) * d_i.unsqueeze(-1);  // (1, H, W, 3)
        const torch::Tensor from_j = X - t_ji[0];
        const torch::Tensor cos_angle =
            (X * from_j).sum(-1) / (X.norm(2, -1) * from_j.norm(2, -1)).clamp_min(1e-12);
        const double min_cos = std::cos(options.min_triangulation_angle_deg * M_PI / 180.0);
        good = good & (cos_angle <= min_cos);
      }
      reprojected.push_back((z * okf)[0]);
      relative.push_back(rel[0]);
      pixel.push_back(pix[0]);
      consistent.push_back(good.to(depth.scalar_type())[0]);
    }
    reprojected_rows.push_back(torch::stack(reprojected));
    relative_rows.push_back(torch::stack(relative));
    pixel_rows.push_back(torch::stack(pixel));
    consistent_rows.push_back(torch::stack(consistent));
  }
  result.reprojected_depth = torch::stack(reprojected_rows);
  result.relative_error = torch::stack(relative_rows);
  result.pixel_error = torch::stack(pixel_rows);
  result.consistent = torch::stack(consistent_rows);
  result.count = result.consistent.sum(1);
  result.valid = ((result.count >= options.min_consistent_views) & (depth.squeeze(1) > 0)).to(depth.scalar_type());
  return result;
}

}  // namespace network
}  // namespace mvs2
