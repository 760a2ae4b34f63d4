// Photometric refinement of the network's depth at the image's full resolution (torch-free).
//
// The network regresses depth on a 1/4-scale cost volume and upsamples it: right to a few per cent almost
// everywhere, but blurred below that scale (docs/BENCHMARKS.md, "Depth: photometric refinement"). This pass is
// the narrow, fine plane sweep of cascade networks done classically, as patch-match stereo scores a plane: for
// every pixel with depth it tries `num_hypotheses` depths d * (1 + k * relative_step) around the network's d, each
// as a small plane with the normal of the network's depth there, warps a sparse window of the reference into
// each source by that plane's homography, scores it by normalized cross-correlation (NCC), and moves to the best
// depth with a parabola through its neighbours' scores. A pixel keeps the network's depth where the photos
// cannot decide: a flat window (no texture), a best score below `min_ncc`, or a best at either end of the tried
// range (the truth is further away than the pass looks, or nowhere). Where the local search fails, an optional
// wide search sweeps the whole depth range; optional patch-match propagation then carries the planes found over
// their neighbours (DepthRefinementOptions).
#pragma once

#include <cstddef>
#include <vector>

#include "core/camera.h"
#include "core/image.h"
#include "core/map.h"
#include "core/pose.h"

namespace mvs2 {
namespace network {

struct DepthRefinementOptions {
  // Window of (2 * radius / step + 1)^2 taps, `step` pixels apart: 9 x 9 pixels sampled 5 x 5 by default.
  int window_radius = 4;
  int window_step = 2;
  // Depths tried per pixel, centred on the network's (odd), and their spacing relative to it.
  int num_hypotheses = 7;
  double relative_step = 0.004;
  // The aggregated NCC a best depth needs; below it the network's depth stays.
  double min_ncc = 0.3;
  // Windows whose grey standard deviation is below this (8-bit levels) are flat: the network's depth stays.
  double min_window_std = 2.0;
  // Where the local search fails (a best score below min_ncc or at an end of the range): sweep this many
  // fronto-parallel depths, uniform in inverse depth over the reference's range, then search locally around
  // the best; the pixel takes that depth when both scores reach wide_min_ncc. 0 = no wide search.
  int wide_hypotheses = 0;
  double wide_min_ncc = 0.6;
  // Where no two sources agree in the wide search, one suffices at this higher score: the depth of the best
  // single-source score of the sweep, where it reaches wide_single_min_ncc and the local search around it scores
  // it as highly. A surface that one of two sources cannot see (occluded there, as the sides of objects seen from
  // a wide baseline often are) then gets seeds for the propagation below. On the rendered blocks_hemi scene (12
  // views 30-50 degrees apart) 0.8 took F at 1% from 0.828 to 0.851, and templeSparseRing kept 97.3% of its
  // points in its box with 1.3 k more inside it (docs/BENCHMARKS.md, "Quality"). 1 or more = off.
  double wide_single_min_ncc = 0.8;
  // Then this many sweeps of patch-match propagation, along the rows and down the columns in turn (right, down,
  // left, up, ...): every pixel with a textured window (search_min_window_std) tries the planes (depth and
  // normal) of those of its 8 neighbours (4 adjacent, 4 at 5 pixels) that scored better at their own pixels, the
  // best 4 of them, each through its own ray, and takes the one that scores best (as the local search scores:
  // the mean of the better half of the sources that see the window), where that beats its own plane and reaches
  // min_ncc. A surface the network blurred into the background behind it is then taken
  // over from the pixels of it that the searches above did place. The result does not depend on num_threads.
  // 0 = off.
  int propagation_iterations = 0;
  // After the sweeps, the local search once more around every plane the propagation moved a pixel to (its depth
  // and normal, the same 7 depths): a neighbour's plane is taken as it was found there, not refined at this
  // pixel. On the rendered scenes of bench/run_quality_bench.sh at the default preset's other settings it raised
  // F at 0.2% (objects_ring / blocks_hemi / terrain_fwd) 0.919 / 0.719 / 0.397 -> 0.921 / 0.745 / 0.402 and at 1%
  // by 0.001-0.004, for 0.10-0.16 s more per 640x480 view; but at the high preset dinoSparseRing (weak texture)
  // fused 20% fewer pixels (docs/BENCHMARKS.md, "Quality"). Nothing without the propagation.
  bool polish = false;
  // In each sweep, a pixel whose best score is below this also tries its own plane with a random normal (its
  // normal plus a vector whose components are each within +-tan(20 degrees), the range halved every two sweeps),
  // and with that normal and its depth moved by up to 1%: patch match's random refinement, for surfaces whose
  // normal the depth map does not give. 0 = off.
  double perturb_below = 0.0;
  // The searches that look far from the network's depth, the wide one and the propagation, skip windows whose
  // grey standard deviation is below this (8-bit levels): their NCC is mostly noise (a few levels on a dark
  // backdrop), and two sources then agree on a far depth or a neighbour's plane by chance. On templeSparseRing
  // 4 kept 97.3% of the fused points in its box against 97.0% with the flat windows' 2 above, for 0.5% fewer
  // points inside it, and saved a tenth of the refinement's time; the rendered scenes did not change (their
  // windows have more texture).
  double search_min_window_std = 4.0;
  // Bilateral NCC, as colmap's and gipuma's patch-match score: each tap of the reference window weighs
  // exp(-dg^2 / (2 sigma_color^2) - dx^2 / (2 sigma_spatial^2)), dg its grey level's difference to the centre
  // pixel's (8-bit levels) and dx its distance to it (pixels; sigma_spatial = window_radius), in the means, the
  // variances and the covariance. Where a window straddles an occlusion edge, the taps of the other surface
  // then weigh little, so the pixel's own surface decides its depth instead of the one in front of it.
  // 0 = plain NCC (every tap alike).
  double bilateral_sigma_color = 0.0;
  // LibTorch-free worker threads (-1 = all cores).
  int num_threads = -1;

  void Check() const;
};

// A view as the refinement sees it: its camera (pinhole, at the size of `grey`), pose and grey image (row-major,
// 8-bit levels as floats).
struct RefinementView {
  Camera camera;
  Pose pose;
  std::vector<float> grey;
  // The view's depth range (the wide search's); unused without it.
  double depth_min = 0.0, depth_max = 0.0;
};

struct DepthRefinementStats {
  size_t pixels = 0;       // pixels with depth
  size_t refined = 0;      // moved to the photometric optimum
  size_t flat = 0;         // kept: flat window
  size_t low_score = 0;    // kept: best score below min_ncc, or no source sees the window
  size_t range_edge = 0;   // kept: best at an end of the tried range
  size_t wide = 0;         // moved to the optimum of the wide search
  size_t propagated = 0;   // took a neighbour's plane in the propagation (counted once per pixel and sweep)
  size_t polished = 0;     // moved again by the polish after the propagation
  size_t perturbed = 0;    // took a perturbed plane of its own in the propagation (once per pixel and sweep)
  size_t fallback = 0;     // refined again against further sources (a caller's second pass; not RefineDepth's)
  double seconds = 0.0;

  // Every count and the time of `other` added (the stats of several views).
  DepthRefinementStats& operator+=(const DepthRefinementStats& other);
};

// Grey levels of an interleaved RGB image (ITU-R 601 weights), row-major.
std::vector<float> GreyFromRgb(const unsigned char* rgb, int width, int height);

// The refined depth of `reference` (same size as reference.grey) against `sources`; the sources' scores are
// aggregated as the mean of the better half (rounded up) of those that see the whole window, so one occluded
// source does not decide. Pixels without depth stay without.
//
// With `active` (the depth map's size; may be null): only its non-zero pixels are searched and take planes; the
// others keep their depth, and score their own planes against these sources only to lend them to active
// neighbours in the propagation (those within the propagation's reach). A second refinement against further
// sources, of the pixels the first one left unconfirmed, is this (pipelines' --refine_fallback_views).
// With `scores` (may be null): each pixel's aggregated score of its final plane against these sources, as the
// propagation scores it; NaN where no plane was scored (no depth, near the border, a window without the searches'
// texture, or outside `active`'s reach), -2 where no source sees the window. Stats count the active pixels only.
DepthMap RefineDepth(const RefinementView& reference, const DepthMap& depth, const std::vector<RefinementView>& sources,
                     const DepthRefinementOptions& options, DepthRefinementStats* stats = nullptr,
                     const Mask* active = nullptr, DepthMap* scores = nullptr);

// The stride (pixels) of the normals of a refined depth map (core's NormalsFromDepth): the refinement moves every
// pixel on its own, and its pixel-scale noise tilts normals taken over +-1 pixel. On the synthetic scenes 68% of
// the normals over +-3 are within 10 degrees of the truth, 53% over +-1 (the network's smooth depth: 71%); on
// the Middlebury rings, fusing maps with the network's normals instead kept up to half fewer points.
constexpr int kRefinedNormalStride = 3;

}  // namespace network
}  // namespace mvs2
