// Differentiable plane-sweep and per-pixel-depth warping between pinhole views.
//
// Conventions (core/camera.h): pixel (col, row) has its centre at (col + 0.5, row + 0.5); K is the 3x3
// calibration matrix at the resolution of the map being warped; poses map world to camera. A "relative pose"
// (R, t) maps the reference camera's frame into the source camera's: x_src = R x_ref + t.
#pragma once

#include <torch/types.h>

namespace mvs2 {
namespace network {

struct Projection {
  torch::Tensor pixels;  // (B, D, H, W, 2): source pixel coordinates (x right, y down, corner convention)
  torch::Tensor depth;   // (B, D, H, W): z of the point in the source camera
  torch::Tensor valid;   // (B, D, H, W) float: 1 where z > 0 and the bilinear footprint lies inside the source
};

// Projects every reference pixel centre, at each of its D depths, into the source camera.
//   K_ref, K_src: (B, 3, 3); R: (B, 3, 3); t: (B, 3); depth: (B, D, H, W) z-depths in the reference camera.
//   src_width, src_height: size of the source map the pixels refer to.
Projection ProjectToSource(const torch::Tensor& K_ref, const torch::Tensor& K_src, const torch::Tensor& R,
                           const torch::Tensor& t, const torch::Tensor& depth, int64_t src_width,
                           int64_t src_height);

// Source pixel coordinates (B, D, H, W, 2) to grid_sample's normalised coordinates (align_corners = false);
// where valid is 0 the sample is moved outside the image, so zero padding returns 0 there.
torch::Tensor PixelsToGrid(const torch::Tensor& pixels, const torch::Tensor& valid, int64_t src_width,
                           int64_t src_height);

// Bilinear samples of src (B, C, Hs, Ws) at grid (B, D, H, W, 2) in ONE grid_sample call (all planes batched
// as rows, so every thread works on the whole volume); zero outside. Returns (B, C, D, H, W).
torch::Tensor SampleVolume(const torch::Tensor& src, const torch::Tensor& grid);

// Relative poses from world-to-camera matrices: ref (4, 4) and sources (S, 4, 4) give R (S, 3, 3) and
// t (S, 3) with x_src = R x_ref + t.
void RelativePoses(const torch::Tensor& world_to_ref, const torch::Tensor& world_to_src, torch::Tensor* R,
                   torch::Tensor* t);

// K (..., 3, 3) for a map scaled by (sx, sy) under the corner convention: fx, cx scale by sx; fy, cy by sy.
torch::Tensor ScaleIntrinsics(const torch::Tensor& K, double sx, double sy);

// Features of S source views warped onto D fronto-parallel planes of one reference view.
//   src_features: (S, C, Hs, Ws); K_ref: (3, 3); K_src: (S, 3, 3) both at feature resolution;
//   R: (S, 3, 3), t: (S, 3); plane_depths: (D,); ref_height, ref_width: size of the reference volume.
// Returns warped (S, C, D, H, W) (zero where invalid) and valid (S, D, H, W).
void WarpOntoPlanes(const torch::Tensor& src_features, const torch::Tensor& K_ref, const torch::Tensor& K_src,
                    const torch::Tensor& R, const torch::Tensor& t, const torch::Tensor& plane_depths,
                    int64_t ref_height, int64_t ref_width, torch::Tensor* warped, torch::Tensor* valid);

// Source maps warped into the reference with a per-pixel reference depth (view synthesis).
//   src: (B, C, Hs, Ws); depth: (B, 1, H, W); K_ref, K_src: (B, 3, 3); R: (B, 3, 3); t: (B, 3).
// Returns warped (B, C, H, W) and valid (B, 1, H, W); pixels with depth <= 0 are invalid.
void WarpWithDepth(const torch::Tensor& src, const torch::Tensor& depth, const torch::Tensor& K_ref,
                   const torch::Tensor& K_src, const torch::Tensor& R, const torch::Tensor& t,
                   torch::Tensor* warped, torch::Tensor* valid);

}  // namespace network
}  // namespace mvs2
