#include "network/homography.h"

#include <torch/nn/functional/vision.h>

#include "core/error.h"

namespace mvs2 {
namespace network {
namespace {

constexpr double kMinDepth = 1e-6;

// Homogeneous pixel centres (3, H * W) in row-major order.
torch::Tensor PixelCentres(int64_t height, int64_t width, const torch::TensorOptions& options) {
  const torch::Tensor ys = torch::arange(height, options).add_(0.5);
  const torch::Tensor xs = torch::arange(width, options).add_(0.5);
  const std::vector<torch::Tensor> grid = torch::meshgrid({ys, xs}, "ij");
  return torch::stack({grid[1].reshape({-1}), grid[0].reshape({-1}), torch::ones({height * width}, options)});
}

void CheckShape(const torch::Tensor& tensor, std::initializer_list<int64_t> shape, const char* name) {
  bool ok = tensor.dim() == static_cast<int64_t>(shape.size());
  int64_t i = 0;
  for (const int64_t s : shape) {
    if (ok && s >= 0 && tensor.size(i) != s) ok = false;
    ++i;
  }
  MVS2_CHECK(ok, name << ": unexpected shape " << tensor.sizes());
}

}  // namespace

Projection ProjectToSource(const torch::Tensor& K_ref, const torch::Tensor& K_src, const torch::Tensor& R,
                           const torch::Tensor& t, const torch::Tensor& depth, int64_t src_width,
                           int64_t src_height) {
  MVS2_CHECK(depth.dim() == 4, "ProjectToSource: depth must be (B, D, H, W), got " << depth.sizes());
  const int64_t B = depth.size(0), D = depth.size(1), H = depth.size(2), W = depth.size(3);
  CheckShape(K_ref, {B, 3, 3}, "ProjectToSource: K_ref");
  CheckShape(K_src, {B, 3, 3}, "ProjectToSource: K_src");
  CheckShape(R, {B, 3, 3}, "ProjectToSource: R");
  CheckShape(t, {B, 3}, "ProjectToSource: t");
  // x_src(d) = d * (K_src R K_ref^-1 p) + K_src t: one matrix per view, then a multiply-add per plane.
  const torch::Tensor p = PixelCentres(H, W, depth.options());                    // (3, HW)
  const torch::Tensor A = torch::matmul(torch::matmul(K_src, R), torch::inverse(K_ref));  // (B, 3, 3)
  const torch::Tensor rays = torch::matmul(A, p);                                 // (B, 3, HW)
  const torch::Tensor b = torch::matmul(K_src, t.unsqueeze(2));                  // (B, 3, 1)
  const torch::Tensor d = depth.reshape({B, D, 1, H * W});
  const torch::Tensor X = d * rays.unsqueeze(1) + b.unsqueeze(1);                // (B, D, 3, HW)
  const torch::Tensor z = X.select(2, 2);
  const torch::Tensor z_safe = z.clamp_min(kMinDepth);
  const torch::Tensor x = X.select(2, 0) / z_safe;
  const torch::Tensor y = X.select(2, 1) / z_safe;
  const torch::Tensor inside = (z > kMinDepth) & (x >= 0.5) & (x <= src_width - 0.5) & (y >= 0.5) &
                               (y <= src_height - 0.5);
  Projection projection;
  projection.pixels = torch::stack({x, y}, -1).reshape({B, D, H, W, 2});
  projection.depth = z.reshape({B, D, H, W});
  projection.valid = inside.to(depth.scalar_type()).reshape({B, D, H, W});
  return projection;
}

torch::Tensor PixelsToGrid(const torch::Tensor& pixels, const torch::Tensor& valid, int64_t src_width,
                           int64_t src_height) {
  const torch::Tensor scale =
      torch::tensor({2.0 / src_width, 2.0 / src_height}, pixels.options()).view({1, 1, 1, 1, 2});
  const torch::Tensor grid = pixels * scale - 1.0;
  // Outside the image, so zero padding yields 0 (also where z <= 0, whose pixels may fall inside).
  return torch::where(valid.unsqueeze(-1) > 0, grid, torch::full({}, -2.0, grid.options()));
}

torch::Tensor SampleVolume(const torch::Tensor& src, const torch::Tensor& grid) {
  MVS2_CHECK(src.dim() == 4 && grid.dim() == 5 && grid.size(0) == src.size(0) && grid.size(4) == 2,
             "SampleVolume: src " << src.sizes() << " and grid " << grid.sizes() << " do not match");
  const int64_t B = grid.size(0), D = grid.size(1), H = grid.size(2), W = grid.size(3);
  namespace F = torch::nn::functional;
  const torch::Tensor sampled = F::grid_sample(src, grid.reshape({B, D * H, W, 2}),
                                               F::GridSampleFuncOptions()
                                                   .mode(torch::kBilinear)
                                                   .padding_mode(torch::kZeros)
                                                   .align_corners(false));
  return sampled.view({B, src.size(1), D, H, W});
}

void RelativePoses(const torch::Tensor& world_to_ref, const torch::Tensor& world_to_src, torch::Tensor* R,
                   torch::Tensor* t) {
  CheckShape(world_to_ref, {4, 4}, "RelativePoses: world_to_ref");
  CheckShape(world_to_src, {-1, 4, 4}, "RelativePoses: world_to_src");
  const torch::Tensor rel = torch::matmul(world_to_src, torch::inverse(world_to_ref).unsqueeze(0));
  *R = rel.slice(1, 0, 3).slice(2, 0, 3);
  *t = rel.slice(1, 0, 3).select(2, 3);
}

torch::Tensor ScaleIntrinsics(const torch::Tensor& K, double sx, double sy) {
  const torch::Tensor scale = torch::tensor({sx, sy, 1.0}, K.options()).view({3, 1});
  return K * scale;
}

void WarpOntoPlanes(const torch::Tensor& src_features, const torch::Tensor& K_ref, const torch::Tensor& K_src,
                    const torch::Tensor& R, const torch::Tensor& t, const torch::Tensor& plane_depths,
                    int64_t ref_height, int64_t ref_width, torch::Tensor* warped, torch::Tensor* valid) {
  MVS2_CHECK(src_features.dim() == 4, "WarpOntoPlanes: src_features must be (S, C, H, W), got "
                                          << src_features.sizes());
  MVS2_CHECK(plane_depths.dim() == 1, "WarpOntoPlanes: plane_depths must be (D,), got " << plane_depths.sizes());
  const int64_t S = src_features.size(0), D = plane_depths.size(0);
  const torch::Tensor depth = plane_depths.view({1, D, 1, 1}).expand({S, D, ref_height, ref_width});
  const Projection projection = ProjectToSource(K_ref.unsqueeze(0).expand({S, 3, 3}), K_src, R, t, depth,
                                                src_features.size(3), src_features.size(2));
  const torch::Tensor grid =
      PixelsToGrid(projection.pixels, projection.valid, src_features.size(3), src_features.size(2));
  *warped = SampleVolume(src_features, grid);
  *valid = projection.valid;
}

void WarpWithDepth(const torch::Tensor& src, const torch::Tensor& depth, const torch::Tensor& K_ref,
                   const torch::Tensor& K_src, const torch::Tensor& R, const torch::Tensor& t,
                   torch::Tensor* warped, torch::Tensor* valid) {
  MVS2_CHECK(depth.dim() == 4 && depth.size(1) == 1, "WarpWithDepth: depth must be (B, 1, H, W), got "
                                                         << depth.sizes());
  const Projection projection = ProjectToSource(K_ref, K_src, R, t, depth, src.size(3), src.size(2));
  const torch::Tensor v = projection.valid * (depth > 0).to(depth.scalar_type());
  const torch::Tensor grid = PixelsToGrid(projection.pixels, v, src.size(3), src.size(2));
  *warped = SampleVolume(src, grid).squeeze(2);
  *valid = v;
}

}  // namespace network
}  // namespace mvs2
