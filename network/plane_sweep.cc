#include "network/plane_sweep.h"

#include <algorithm>

#include <torch/torch.h>

#include "core/error.h"
#include "network/device.h"
#include "network/homography.h"
#include "network/tensor_convert.h"

namespace mvs2 {
namespace network {
namespace {

namespace F = torch::nn::functional;

constexpr double kMaxCost = 2.0;  // 1 - ZNCC of perfectly anti-correlated windows
// Windows with less variance than this (in [0, 1] grey levels squared) carry no texture to correlate.
constexpr double kMinVariance = 1e-6;

// Box mean over window x window, zero padding; callers only trust pixels whose whole window is valid.
// Separable (a row pass, then a column pass): 2 w instead of w^2 additions per pixel, the sweep's main cost.
torch::Tensor BoxMean(const torch::Tensor& x, int window) {
  const int64_t r = window / 2;
  const torch::Tensor rows = F::avg_pool2d(
      x, F::AvgPool2dFuncOptions({1, window}).stride(1).padding({0, r}).count_include_pad(true));
  return F::avg_pool2d(rows,
                       F::AvgPool2dFuncOptions({window, 1}).stride(1).padding({r, 0}).count_include_pad(true));
}

// (1, 1, H, W) grey in [0, 1] at the working size. Halving blurs with [1 2 1] / 4 and keeps the even pixels,
// so half-size pixel (c, r) is centred on full-size map pixel (2c, 2r), the point Camera::scaled assigns to it
// (a 2x2 block mean would be centred half a full pixel off).
torch::Tensor GreyTensor(const RgbImage& image, int downscale) {
  torch::Tensor grey = ImageTensor(image).mean(0, true).unsqueeze(0);
  if (downscale == 2) {
    const torch::Tensor taps = torch::tensor({0.25f, 0.5f, 0.25f});
    const torch::Tensor kernel = torch::outer(taps, taps).view({1, 1, 3, 3});
    const int64_t H = grey.size(2) / 2, W = grey.size(3) / 2;
    grey = F::conv2d(F::pad(grey, F::PadFuncOptions({1, 1, 1, 1}).mode(torch::kReplicate)), kernel,
                     F::Conv2dFuncOptions().stride(2))
               .slice(2, 0, H)
               .slice(3, 0, W)
               .contiguous();
  }
  return grey;
}

Camera WorkingCamera(const Camera& camera, int downscale) {
  return downscale == 1 ? camera : camera.scaled(camera.width() / downscale, camera.height() / downscale);
}

}  // namespace

void PlaneSweepOptions::Check() const {
  MVS2_CHECK(num_depths >= 2, "PlaneSweepOptions.num_depths must be at least 2, got " << num_depths);
  MVS2_CHECK(window >= 3 && window % 2 == 1, "PlaneSweepOptions.window must be odd and at least 3, got " << window);
  MVS2_CHECK(downscale == 1 || downscale == 2, "PlaneSweepOptions.downscale must be 1 or 2, got " << downscale);
  MVS2_CHECK(min_sources >= 1, "PlaneSweepOptions.min_sources must be at least 1, got " << min_sources);
  MVS2_CHECK(max_cost > 0.0, "PlaneSweepOptions.max_cost must be positive, got " << max_cost);
  MVS2_CHECK(planes_per_chunk >= 1, "PlaneSweepOptions.planes_per_chunk must be positive, got " << planes_per_chunk);
  MVS2_CHECK(num_threads >= -1, "PlaneSweepOptions.num_threads must be -1, 0 or positive, got " << num_threads);
}

PlaneSweepDepth PlaneSweepReference(const std::vector<View>& views, const std::vector<RgbImage>& images,
                                    int reference, const std::vector<int>& sources,
                                    const PlaneSweepOptions& options) {
  options.Check();
  MVS2_CHECK_EQ(views.size(), images.size(), "plane sweep: one image per view");
  MVS2_CHECK(reference >= 0 && reference < static_cast<int>(views.size()),
             "plane sweep: reference index " << reference << " is outside the " << views.size() << " views");
  MVS2_CHECK(!sources.empty(), "plane sweep: view '" << views[reference].name << "' has no sources");
  for (const int s : sources) {
    MVS2_CHECK(s >= 0 && s < static_cast<int>(views.size()) && s != reference,
               "plane sweep: source index " << s << " of view '" << views[reference].name << "' is invalid");
  }
  for (size_t k = 0; k < views.size(); ++k) {
    MVS2_CHECK(images[k].width() == views[k].camera.width() && images[k].height() == views[k].camera.height(),
               "plane sweep: image of view '" << views[k].name << "' is " << images[k].width() << "x"
                                              << images[k].height() << ", its camera " << views[k].camera.ToString());
    MVS2_CHECK(images[k].width() >= 2 * options.window && images[k].height() >= 2 * options.window,
               "plane sweep: image of view '" << views[k].name << "' is too small (" << images[k].width() << "x"
                                              << images[k].height() << ") for window " << options.window);
  }
  const View& ref = views[reference];
  MVS2_CHECK(ref.HasDepthRange(), "plane sweep: view '" << ref.name << "' has no depth range [" << ref.depth_min
                                                        << ", " << ref.depth_max << "]");
  if (options.num_threads != 0) SetTorchThreads(options.num_threads);
  torch::NoGradGuard no_grad;

  const int ds = options.downscale;
  const Camera ref_camera = WorkingCamera(ref.camera, ds);
  const int64_t H = ref_camera.height(), W = ref_camera.width(), D = options.num_depths;
  const int win = options.window;
  const torch::Tensor K_ref = MapConventionIntrinsics(ref_camera);
  const torch::Tensor T_ref = PoseTensor(ref.pose);

  // Reference window statistics, once.
  const torch::Tensor ref_grey = GreyTensor(images[reference], ds);  // (1, 1, H, W)
  const torch::Tensor ref_mean = BoxMean(ref_grey, win);
  const torch::Tensor ref_var = (BoxMean(ref_grey * ref_grey, win) - ref_mean * ref_mean).clamp_min(0.0);
  const torch::Tensor ref_textured = ref_var > kMinVariance;

  torch::Tensor planes;
  if (options.inverse_depth) {
    planes = 1.0 / torch::linspace(1.0 / ref.depth_max, 1.0 / ref.depth_min, D, torch::kFloat);
  } else {
    planes = torch::linspace(ref.depth_min, ref.depth_max, D, torch::kFloat);
  }

  // Sums over the sources of the cost and of the count of sources seeing each (plane, pixel).
  torch::Tensor cost_sum = torch::zeros({D, H, W});
  torch::Tensor count = torch::zeros({D, H, W});
  const double full_window = 1.0 - 0.5 / (win * win);  // the whole window valid (box mean of 0/1 validity)
  for (const int s : sources) {
    const Camera src_camera = WorkingCamera(views[s].camera, ds);
    const torch::Tensor src_grey = GreyTensor(images[s], ds);
    const torch::Tensor K_src = MapConventionIntrinsics(src_camera).unsqueeze(0);
    torch::Tensor R, t;
    RelativePoses(T_ref, PoseTensor(views[s].pose).unsqueeze(0), &R, &t);
    for (int64_t d0 = 0; d0 < D; d0 += options.planes_per_chunk) {
      const int64_t d1 = std::min<int64_t>(D, d0 + options.planes_per_chunk), Dc = d1 - d0;
      torch::Tensor warped, valid;
      WarpOntoPlanes(src_grey, K_ref, K_src, R, t, planes.slice(0, d0, d1), H, W, &warped, &valid);
      // (Dc, 1, H, W): each plane an image, so the window sums are 2D box filters.
      const torch::Tensor w = warped.view({Dc, 1, H, W});
      const torch::Tensor v = valid.view({Dc, 1, H, W});
      const torch::Tensor seen = BoxMean(v, win) > full_window;
      const torch::Tensor mean = BoxMean(w, win);
      const torch::Tensor var = (BoxMean(w * w, win) - mean * mean).clamp_min(0.0);
      const torch::Tensor cov = BoxMean(w * ref_grey, win) - mean * ref_mean;
      const torch::Tensor zncc = (cov / torch::sqrt(var * ref_var + 1e-12)).clamp(-1.0, 1.0);
      // A textureless window (either side) cannot match: the cost of an uncorrelated pair.
      const torch::Tensor textured = (var > kMinVariance) & ref_textured;
      const torch::Tensor cost = torch::where(textured, 1.0 - zncc, torch::ones_like(zncc));
      const torch::Tensor seen_f = seen.to(torch::kFloat);
      cost_sum.slice(0, d0, d1).add_((cost * seen_f).view({Dc, H, W}));
      count.slice(0, d0, d1).add_(seen_f.view({Dc, H, W}));
    }
  }
  const torch::Tensor cost = torch::where(count > 0, cost_sum / count.clamp_min(1.0), torch::full({}, kMaxCost));

  // Winner-take-all, then a parabola through the neighbours' costs (plane-index space).
  const auto best = cost.min(0);
  const torch::Tensor best_cost = std::get<0>(best), best_index = std::get<1>(best);  // (H, W)
  torch::Tensor position = best_index.to(torch::kFloat);
  if (options.subpixel) {
    const torch::Tensor below = (best_index - 1).clamp(0, D - 1), above = (best_index + 1).clamp(0, D - 1);
    const torch::Tensor c_below = cost.gather(0, below.unsqueeze(0))[0];
    const torch::Tensor c_above = cost.gather(0, above.unsqueeze(0))[0];
    const torch::Tensor curvature = c_below - 2.0 * best_cost + c_above;
    const torch::Tensor interior = (best_index > 0) & (best_index < D - 1) & (curvature > 1e-9);
    const torch::Tensor offset = ((c_below - c_above) / (2.0 * curvature.clamp_min(1e-9))).clamp(-0.5, 0.5);
    position = position + torch::where(interior, offset, torch::zeros_like(offset));
  }
  // Plane index to depth, linear between the planes in the sampled space (depth or inverse depth).
  torch::Tensor depth;
  if (options.inverse_depth) {
    const double a = 1.0 / ref.depth_max, b = 1.0 / ref.depth_min;
    depth = 1.0 / (a + (b - a) * position / static_cast<double>(D - 1));
  } else {
    depth = ref.depth_min + (ref.depth_max - ref.depth_min) * position / static_cast<double>(D - 1);
  }
  const torch::Tensor best_count = count.gather(0, best_index.unsqueeze(0))[0];
  const torch::Tensor keep = (best_count >= options.min_sources) & (best_cost <= options.max_cost);
  depth = torch::where(keep, depth, torch::zeros_like(depth));

  PlaneSweepDepth result;
  result.depth = TensorToMap(depth);
  result.cost = TensorToMap(best_cost);
  result.sources = TensorToMap(best_count);
  return result;
}

std::vector<PlaneSweepDepth> PlaneSweepGroup(const std::vector<View>& views, const std::vector<RgbImage>& images,
                                             const PlaneSweepOptions& options) {
  MVS2_CHECK(views.size() >= 2, "plane sweep: a group needs at least 2 views, got " << views.size());
  std::vector<PlaneSweepDepth> results;
  for (int i = 0; i < static_cast<int>(views.size()); ++i) {
    std::vector<int> sources;
    for (int j = 0; j < static_cast<int>(views.size()); ++j) {
      if (j != i) sources.push_back(j);
    }
    results.push_back(PlaneSweepReference(views, images, i, sources, options));
  }
  return results;
}

}  // namespace network
}  // namespace mvs2
