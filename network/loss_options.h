// Options of the unsupervised MVS2 losses (paper section 3.3, DESIGN.md "Unsupervised losses"). Torch-free, so
// the training CLI and a checkpoint's header can carry them; the losses themselves are in network/losses.h.
#pragma once

#include <string>

namespace mvs2 {
namespace network {

struct LossOptions {
  // --- The terms (each can be switched off for the paper's ablations, see Ablation()).
  // View synthesis: the unary term L_u(i, j) + L_u(j, i) of every pair (photometric error of the first-order
  // synthesis I'_{j->i}).
  bool use_unary = true;
  // View synthesis: the edge-aware first- and second-order depth smoothness L_s.
  bool use_smoothness = true;
  // Cross-view consistency (CC), image part: L_m, the unary term between I_i and its second-order synthesis
  // I''_{j->i} (warped into j with D_j and back with D_i).
  bool use_image_consistency = true;
  // Cross-view consistency (CC), depth part: L_d = phi(D_i - D''_{j->i}) on the depth normalised by mean D_i.
  bool use_depth_consistency = true;
  // Multi-view brightness consistency (BC): L_b, the unary term between the second-order syntheses of view i
  // through two different views j and k.
  bool use_brightness_consistency = true;

  // --- Weights (paper values).
  double unary_weight = 0.8;       // w_u, also applied inside L_m and L_b (both are synthesis losses)
  double smoothness_weight = 0.1;  // w_s
  double l1_weight = 0.5;          // lambda_1: phi(I - I')
  double gradient_weight = 0.8;    // lambda_2: phi(grad I - grad I')
  double ssim_weight = 0.5;        // lambda_3: (1 - SSIM(I, I')) / 2, 3x3 windows
  double census_weight = 0.2;      // lambda_4: phi(C(I) - C(I')), soft census transform; 0 skips computing it
  double image_consistency_weight = 0.3;  // lambda_5 (L_m)
  double depth_consistency_weight = 0.3;  // lambda_6 (L_d)
  double smoothness_alpha1 = 0.5;  // edge weight exp(-alpha1 |grad I|) of the first-order term
  double smoothness_alpha2 = 0.5;  // edge weight exp(-alpha2 |grad^2 I|) of the second-order term
  int census_window = 7;           // odd side of the census window

  // --- The unoccluded mask M of every pair (the cross-view check of consistency.h, bilinear, detached).
  bool use_occlusion_mask = true;
  // Looser than the test-time filter: the depths being trained are noisy, and M should drop occlusions, not
  // every pixel that is still wrong.
  double occlusion_depth_tau = 0.05;  // relative depth difference
  double occlusion_pixel_tau = 2.0;   // reprojection error in pixels; <= 0 disables
  // Where M keeps less than this fraction of the pixels that warp validly for a pair (an untrained network's
  // depths agree nowhere), that pair uses the warp validity alone, so training from scratch gets a signal.
  double min_mask_coverage = 0.25;

  // Throws mvs2::Error naming the first bad field and its value.
  void Check() const;

  // "key=value" lines, one field each; FromText is strict (unknown, duplicate or missing key, unparsable value:
  // error naming it) and checks the result.
  std::string ToText() const;
  static LossOptions FromText(const std::string& text);

  // The paper's loss ablations, by name:
  //   "full"            all terms (Table 2 (d), Table 3 (c)).
  //   "no_consistency"  view synthesis only: L_m, L_d and L_b off (Table 2 (c), "w/o view consistency").
  //   "bc_only"         consistency through L_b only: L_m and L_d off (Table 3 (a), "BC").
  //   "cc_only"         consistency through L_m and L_d only: L_b off (Table 3 (b), "CC").
  // Every other field keeps its default. An unknown name throws, listing the known ones.
  static LossOptions Ablation(const std::string& name);

  bool operator==(const LossOptions& other) const { return ToText() == other.ToText(); }
  bool operator!=(const LossOptions& other) const { return !(*this == other); }
};

}  // namespace network
}  // namespace mvs2
