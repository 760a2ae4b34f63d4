// Options of the MVS2 network and of the cross-view depth consistency check. Torch-free, so every layer (and a
// checkpoint's header) can carry them.
#pragma once

#include <string>

namespace mvs2 {
namespace network {

// Image sizes are padded (bottom/right, intrinsics unchanged) to a multiple of this; the matching features,
// cost volume and coarse depth live at 1 / kNetworkStride of the input resolution.
constexpr int kNetworkStride = 4;

// Sane upper limits of NetworkOptions (Check): 16-32 times the defaults and the presets. A channel count
// sizes tensors by its square (at 8x base_channels at the coarsest scales), so these keep any checkpoint's
// model under a few GB.
constexpr int kMaxNumViews = 64;
constexpr int kMaxNumDepths = 1024;
constexpr int kMaxChannels = 256;
constexpr int kMaxSpnIterations = 256;

struct NetworkOptions {
  // Views per group in training (N): each one is the reference once. Inference accepts any group of >= 2.
  int num_views = 3;
  // Fronto-parallel depth planes (D) between each reference view's own depth_min and depth_max.
  int num_depths = 128;
  // Sample the planes uniformly in inverse depth (better for deep scenes) instead of uniformly in depth.
  bool inverse_depth = false;
  // Channels of the 2D extractor at full resolution; doubled at 1/2, 1/4 and 1/8.
  int base_channels = 8;
  // F: channels of the 1/4-resolution matching features, the ones warped onto every plane. Low on purpose:
  // the warp is the largest cost of a forward pass and scales with F.
  int feature_channels = 8;
  // Channels of the guidance features that drive the SPN affinities and the guided upsampling.
  int guidance_channels = 16;
  // The paper's cost volume (section 3.1, Table 2 (b)): the reference view's own features join the variance
  // of the warped features in the regularizer's input. false: the variance alone, as in MVSNet (the ablation).
  bool reference_features = true;
  // Channels of the 3D U-Net at its finest scale; doubled at each of the three coarser scales.
  int regularizer_channels = 8;
  // Propagation steps of the SPN refinement; 0 disables refinement (the soft-argmin depth is upsampled).
  int spn_iterations = 8;
  // Guided (learned convex) upsampling from 1/4 to the input resolution; false: bilinear upsampling.
  bool guided_upsampling = true;

  // Throws mvs2::Error naming the first bad field and its value (also above the limits above).
  void Check() const;

  // "key=value" lines, one field each, for checkpoints and logs; FromText is strict (unknown or missing key,
  // unparsable value: error naming it) and checks the result. Keys added after the first checkpoints were
  // written (reference_features) take their default when missing, so older checkpoints keep loading.
  std::string ToText() const;
  static NetworkOptions FromText(const std::string& text);

  bool operator==(const NetworkOptions& other) const { return ToText() == other.ToText(); }
  bool operator!=(const NetworkOptions& other) const { return !(*this == other); }
};

// The cross-view ("geometric") depth consistency of paper section 3.2: a pixel of view i is consistent with
// view j when its depth, warped into j, resampled from D_j and warped back into i, returns to itself.
struct ConsistencyOptions {
  // Largest relative depth difference |D_i - D''_{j->i}| / D_i of a consistent pixel (the paper's tau, made
  // relative so it does not depend on the scene's scale).
  double depth_tau = 0.01;
  // Largest reprojection error in pixels of view i (where the point of D_j lands back in i); <= 0 disables.
  double pixel_tau = 1.0;
  // Resample D_j bilinearly (differentiable; mixes depths across discontinuities) instead of at the nearest
  // pixel (the test-time filter).
  bool bilinear = false;
  // A pixel passes the geometric filter when at least this many neighbours are consistent with it.
  int min_consistent_views = 1;
  // A neighbour j counts as consistent only where the rays from both camera centres to the pixel's point (of
  // D_i) meet at an angle of at least this many degrees (COLMAP's filter_min_triangulation_angle): a point
  // seen along almost the same ray gives no evidence of its depth. 0 = no such check.
  double min_triangulation_angle_deg = 0.0;

  void Check() const;
};

}  // namespace network
}  // namespace mvs2
