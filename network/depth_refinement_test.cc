#include "network/depth_refinement.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <utility>
#include <vector>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "core/error.h"
#include "network/testing_scene.h"

namespace mvs2 {
namespace network {
namespace {

// The test renderer samples pixel (row, col) at the image point (col + 0.5, row + 0.5); the refinement uses the
// dense maps' convention (col, row). The same camera with its principal point moved by half a pixel describes the
// rendered images in that convention.
Camera MapConventionCamera(const Camera& camera) {
  Eigen::Matrix3d K = camera.K();
  K(0, 2) -= 0.5;
  K(1, 2) -= 0.5;
  return Camera::FromK(camera.width(), camera.height(), K);
}

struct Rendered {
  std::vector<RefinementView> views;  // [0] the reference
  DepthMap truth;                     // the reference's exact depth
};

// The middle camera of a row is the reference (views[0]), so that the sources lie on both sides. Surfaces nearer
// than near_depth have their grey levels scaled by near_gain in every view (a darker object).
Rendered RenderRow(const test::SyntheticScene& scene, int num_views, int width, int height, float near_depth = 0.0f,
                   float near_gain = 1.0f) {
  const auto cameras = test::CameraRow(num_views, width, height, 0.7);
  Rendered out;
  const int reference = num_views / 2;
  for (int k = 0; k < num_views; ++k) {
    const int index = k == 0 ? reference : (k == reference ? 0 : k);
    const test::SyntheticView view = test::RenderView(scene, cameras[index].first, cameras[index].second,
                                                      "v" + std::to_string(index), 3.0, 8.0);
    RefinementView r;
    r.camera = MapConventionCamera(view.view.camera);
    r.pose = view.view.pose;
    r.grey = GreyFromRgb(view.rgb.data().data(), view.rgb.width(), view.rgb.height());
    for (size_t i = 0; i < r.grey.size(); ++i) {
      const float d = view.depth.data()[i];
      if (d > 0.0f && d < near_depth) r.grey[i] = std::round(r.grey[i] * near_gain);
    }
    r.depth_min = 3.0;
    r.depth_max = 8.0;
    if (k == 0) out.truth = view.depth;
    out.views.push_back(std::move(r));
  }
  return out;
}

Rendered RenderSlantedPlane(int num_views) { return RenderRow(test::SlantedPlaneScene(), num_views, 96, 72); }

// Fraction of the pixels with a true depth and a full window whose depth is within `tolerance` (relative).
double FractionWithin(const DepthMap& depth, const DepthMap& truth, double tolerance, int margin) {
  size_t total = 0, good = 0;
  for (int row = margin; row < truth.height() - margin; ++row) {
    for (int col = margin; col < truth.width() - margin; ++col) {
      const float t = truth.at(row, col);
      if (!(t > 0.0f)) continue;
      ++total;
      if (std::abs(depth.at(row, col) - t) <= tolerance * t) ++good;
    }
  }
  return total == 0 ? 0.0 : static_cast<double>(good) / total;
}

DepthMap Scaled(const DepthMap& depth, float factor) {
  DepthMap out = depth;
  for (float& d : out.data()) d *= factor;
  return out;
}

// The whole plane 25% too far (outside the local search's range), but for a 6 x 6 patch at its true depth: as the
// network's depth where it blurs a surface into the background behind it.
DepthMap FarWithATruePatch(const DepthMap& truth) {
  DepthMap start = Scaled(truth, 1.25f);
  for (int row = 34; row < 40; ++row) {
    for (int col = 46; col < 52; ++col) start.at(row, col) = truth.at(row, col);
  }
  return start;
}

// The propagation's case: the slanted plane seen by three views, the two sources and FarWithATruePatch's start.
struct PatchCase {
  Rendered r = RenderSlantedPlane(3);
  std::vector<RefinementView> sources{r.views.begin() + 1, r.views.end()};
  DepthMap start = FarWithATruePatch(r.truth);
};

TEST(DepthRefinement, MovesADepthOffByAFewTenthsOfAPerCentOntoTheTexturedPlane) {
  const Rendered r = RenderSlantedPlane(3);
  const std::vector<RefinementView> sources(r.views.begin() + 1, r.views.end());
  DepthRefinementOptions options;
  options.num_threads = 2;
  for (const float error : {1.008f, 0.993f}) {
    const DepthMap start = Scaled(r.truth, error);
    ASSERT_LT(FractionWithin(start, r.truth, 0.004, 5), 0.01);
    DepthRefinementStats stats;
    const DepthMap refined = RefineDepth(r.views[0], start, sources, options, &stats);
    // From none within 0.4% to most within 0.2% (0.03 pixels of disparity at these baselines).
    EXPECT_GT(FractionWithin(refined, r.truth, 0.002, 5), 0.75) << "start error " << error;
    EXPECT_GT(FractionWithin(refined, r.truth, 0.004, 5), 0.85) << "start error " << error;
    // Every pixel with a full window (4 pixels from the border) but a few.
    EXPECT_GT(stats.refined, (96 - 8) * (72 - 8) * 9 / 10);
    EXPECT_EQ(stats.wide, 0u);
  }
}

TEST(DepthRefinement, TheBilateralScoreKeepsThePixelsBesideAnOcclusionEdgeOnTheirOwnSurface) {
  // A darker box in front of a plane, both finely textured. Beside the box's outline a window also holds the
  // other surface, which moves differently between the views: plain NCC then scores the pixel's own depth low
  // and keeps the start, or takes the other surface's.
  test::SyntheticScene scene = test::BoxScene();
  scene.texture_scale = 4.0;
  const Rendered r = RenderRow(scene, 3, 160, 120, 5.0f, 0.5f);
  const std::vector<RefinementView> sources(r.views.begin() + 1, r.views.end());
  // The pixels whose window crosses the outline: a depth step of more than 10% within 4 pixels.
  const int width = r.truth.width(), height = r.truth.height();
  DepthMap edge_truth(width, height, 0.0f);
  for (int row = 4; row < height - 4; ++row) {
    for (int col = 4; col < width - 4; ++col) {
      const float t = r.truth.at(row, col);
      bool edge = false;
      for (int dy = -4; dy <= 4 && !edge; ++dy)
        for (int dx = -4; dx <= 4 && !edge; ++dx) edge = std::abs(r.truth.at(row + dy, col + dx) - t) > 0.1f * t;
      if (edge) edge_truth.at(row, col) = t;
    }
  }
  const DepthMap start = Scaled(r.truth, 1.006f);
  DepthRefinementOptions options;
  options.num_threads = 2;
  const DepthMap plain = RefineDepth(r.views[0], start, sources, options);
  const double plain_edge = FractionWithin(plain, edge_truth, 0.004, 4);
  const double plain_all = FractionWithin(plain, r.truth, 0.004, 4);
  EXPECT_GT(plain_all, 0.9);
  // Within 0.4% beside the outline: 0.14 with plain NCC, 0.26 with sigma_color 51 (colmap's 0.2) and 0.20 with
  // 80 (the presets'), the narrower weight the more; many of these pixels are hidden in one source or both.
  // Elsewhere at least as good.
  for (const auto& [sigma, gain] : {std::pair<double, double>{51.0, 1.6}, std::pair<double, double>{80.0, 1.3}}) {
    options.bilateral_sigma_color = sigma;
    const DepthMap bilateral = RefineDepth(r.views[0], start, sources, options);
    EXPECT_GT(FractionWithin(bilateral, edge_truth, 0.004, 4), gain * plain_edge) << "sigma " << sigma;
    EXPECT_GE(FractionWithin(bilateral, r.truth, 0.004, 4), plain_all) << "sigma " << sigma;
  }
}

TEST(DepthRefinement, KeepsTheDepthWhereThePhotosCannotDecide) {
  Rendered r = RenderSlantedPlane(3);
  const DepthMap start = Scaled(r.truth, 1.008f);
  DepthRefinementOptions options;
  options.num_threads = 1;
  // Flat photos: every window is flat, nothing moves.
  for (RefinementView& view : r.views) std::fill(view.grey.begin(), view.grey.end(), 128.0f);
  const std::vector<RefinementView> sources(r.views.begin() + 1, r.views.end());
  DepthRefinementStats stats;
  const DepthMap refined = RefineDepth(r.views[0], start, sources, options, &stats);
  EXPECT_EQ(refined.data(), start.data());
  EXPECT_EQ(stats.refined, 0u);
  EXPECT_GT(stats.flat, stats.pixels * 8 / 10);
  // No sources: nothing to score against.
  EXPECT_EQ(RefineDepth(r.views[0], start, {}, options).data(), start.data());
}

TEST(DepthRefinement, TheWideSearchFindsADepthFarFromTheStartAndTheLocalOneDoesNot) {
  const Rendered r = RenderSlantedPlane(3);
  const std::vector<RefinementView> sources(r.views.begin() + 1, r.views.end());
  const DepthMap start = Scaled(r.truth, 1.25f);  // 25% behind the plane: outside the local range
  DepthRefinementOptions options;
  options.num_threads = 2;
  DepthRefinementStats local_stats;
  const DepthMap local = RefineDepth(r.views[0], start, sources, options, &local_stats);
  EXPECT_LT(FractionWithin(local, r.truth, 0.01, 5), 0.05);
  EXPECT_EQ(local_stats.wide, 0u);

  options.wide_hypotheses = 96;
  DepthRefinementStats stats;
  const DepthMap wide = RefineDepth(r.views[0], start, sources, options, &stats);
  // Found again, within a per cent or two: the sweep's window is fronto-parallel on a plane slanted by 22 degrees.
  EXPECT_GT(FractionWithin(wide, r.truth, 0.02, 5), 0.9);
  EXPECT_GT(FractionWithin(wide, r.truth, 0.01, 5), 0.7);
  EXPECT_GT(stats.wide, stats.pixels / 2);
}

TEST(DepthRefinement, TheWideSearchTakesADepthThatOnlyOneSourceConfirms) {
  // The second source cannot see the plane (its image flat, as where something else hides the surface in it):
  // no two sources agree anywhere along the range, one does, highly.
  Rendered r = RenderSlantedPlane(3);
  std::fill(r.views[2].grey.begin(), r.views[2].grey.end(), 128.0f);
  const std::vector<RefinementView> sources(r.views.begin() + 1, r.views.end());
  const DepthMap start = Scaled(r.truth, 1.25f);
  DepthRefinementOptions options;
  options.num_threads = 2;
  options.wide_hypotheses = 96;
  options.wide_single_min_ncc = 1.0;  // off: two sources must agree
  DepthRefinementStats two_stats;
  const DepthMap two = RefineDepth(r.views[0], start, sources, options, &two_stats);
  EXPECT_LT(FractionWithin(two, r.truth, 0.02, 5), 0.05);
  EXPECT_EQ(two_stats.wide, 0u);

  options.wide_single_min_ncc = DepthRefinementOptions().wide_single_min_ncc;
  DepthRefinementStats stats;
  const DepthMap one = RefineDepth(r.views[0], start, sources, options, &stats);
  EXPECT_GT(FractionWithin(one, r.truth, 0.02, 5), 0.85);
  EXPECT_GT(stats.wide, stats.pixels / 2);

  // Not where the one source's best is weak: noise in place of the first source's image too.
  Rendered noisy = RenderSlantedPlane(3);
  std::fill(noisy.views[2].grey.begin(), noisy.views[2].grey.end(), 128.0f);
  uint32_t state = 12345;
  for (float& v : noisy.views[1].grey) {
    state = state * 1664525u + 1013904223u;
    v = static_cast<float>(state >> 24);
  }
  const std::vector<RefinementView> noisy_sources(noisy.views.begin() + 1, noisy.views.end());
  DepthRefinementStats noisy_stats;
  RefineDepth(noisy.views[0], start, noisy_sources, options, &noisy_stats);
  EXPECT_LT(noisy_stats.wide, noisy_stats.pixels / 100);
}

TEST(DepthRefinement, PropagationCarriesAPlaneFromAPatchOfASurfaceToTheRestOfIt) {
  // No wide search: only the propagation can carry the patch's plane.
  const PatchCase patch;
  const Rendered& r = patch.r;
  const std::vector<RefinementView>& sources = patch.sources;
  const DepthMap& start = patch.start;
  DepthRefinementOptions options;
  options.num_threads = 2;
  const DepthMap local = RefineDepth(r.views[0], start, sources, options);
  EXPECT_LT(FractionWithin(local, r.truth, 0.01, 5), 0.02);

  // Four sweeps (right, down, left, up) carry the patch's plane over the whole surface.
  options.propagation_iterations = 4;
  DepthRefinementStats stats;
  const DepthMap propagated = RefineDepth(r.views[0], start, sources, options, &stats);
  EXPECT_GT(FractionWithin(propagated, r.truth, 0.01, 5), 0.9);
  EXPECT_GT(FractionWithin(propagated, r.truth, 0.004, 5), 0.8);
  EXPECT_GT(stats.propagated, stats.pixels * 8 / 10);
  // One sweep along the rows carries it along the patch's rows only (and 5 pixels up and down, from the
  // farther neighbours): the sweeps are what crosses the image, not many small steps.
  options.propagation_iterations = 1;
  const DepthMap one = RefineDepth(r.views[0], start, sources, options);
  const double fraction = FractionWithin(one, r.truth, 0.01, 5);
  EXPECT_GT(fraction, 0.05);
  EXPECT_LT(fraction, 0.5);

  // The same maps on any number of threads: each sweep reads the lines of the others as the sweep before left
  // them.
  options.propagation_iterations = 4;
  for (const int threads : {1, 3}) {
    options.num_threads = threads;
    EXPECT_EQ(RefineDepth(r.views[0], start, sources, options).data(), propagated.data()) << threads << " threads";
  }
}

TEST(DepthRefinement, ThePolishRefinesThePlanesThePropagationCarried) {
  const PatchCase patch;
  const Rendered& r = patch.r;
  const std::vector<RefinementView>& sources = patch.sources;
  const DepthMap& start = patch.start;
  DepthRefinementOptions options;
  options.num_threads = 2;
  options.propagation_iterations = 4;
  const DepthMap carried = RefineDepth(r.views[0], start, sources, options);
  options.polish = true;
  DepthRefinementStats stats;
  const DepthMap polished = RefineDepth(r.views[0], start, sources, options, &stats);
  // The carried planes are right to 0.4% (the propagation test), but under 0.1% on fewer than half of the
  // pixels: each was found at another pixel, with that pixel's normal. The polish's parabola takes most there.
  EXPECT_LT(FractionWithin(carried, r.truth, 0.001, 5), 0.5);
  EXPECT_GT(FractionWithin(polished, r.truth, 0.001, 5), 0.55);
  EXPECT_GT(FractionWithin(polished, r.truth, 0.002, 5), FractionWithin(carried, r.truth, 0.002, 5) + 0.05);
  EXPECT_GT(FractionWithin(polished, r.truth, 0.01, 5), 0.95);
  EXPECT_GT(stats.polished, stats.propagated / 2);
  // Nothing to polish without the propagation.
  options.propagation_iterations = 0;
  EXPECT_EQ(RefineDepth(r.views[0], start, sources, options).data(), RefineDepth(r.views[0], start, sources,
                                                                                  DepthRefinementOptions()).data());
}

// Mean and count of the scored pixels (not NaN, not -2) of a scores map, and how many score under `below`.
struct ScoreSummary {
  double mean = 0.0;
  size_t scored = 0, under = 0;
};
ScoreSummary SummarizeScores(const DepthMap& scores, float below) {
  ScoreSummary out;
  for (const float v : scores.data()) {
    if (std::isnan(v) || v < -1.5f) continue;
    out.mean += v;
    ++out.scored;
    out.under += v < below ? 1 : 0;
  }
  if (out.scored > 0) out.mean /= out.scored;
  return out;
}

TEST(DepthRefinement, TheRandomRefinementRaisesTheScoresOfPlanesItPerturbs) {
  // A plane slanted by about 45 degrees, and a start that has its depth only at the centre of every 8 x 8 block
  // and holds it across the block (as a network's coarse depth may): its normals are fronto-parallel, and
  // 4 pixels from a centre the depth is off by several per cent, outside the local search's range.
  test::SyntheticScene scene;
  const Eigen::Vector3d n = Eigen::Vector3d(0.9, -0.4, 1.0).normalized();
  scene.planes.push_back({n, n.dot(Eigen::Vector3d(0.0, 0.0, 4.6))});
  scene.texture_scale = 2.0;
  const Rendered r = RenderRow(scene, 3, 96, 72);
  const std::vector<RefinementView> sources(r.views.begin() + 1, r.views.end());
  DepthMap start = r.truth;
  for (int row = 0; row < start.height(); ++row) {
    for (int col = 0; col < start.width(); ++col) {
      start.at(row, col) = r.truth.at(std::min(start.height() - 1, row / 8 * 8 + 4), std::min(start.width() - 1, col / 8 * 8 + 4));
    }
  }
  DepthRefinementOptions options;
  options.num_threads = 2;
  options.propagation_iterations = 4;
  DepthMap plain_scores, perturbed_scores;
  DepthRefinementStats plain_stats, stats;
  const DepthMap plain = RefineDepth(r.views[0], start, sources, options, &plain_stats, nullptr, &plain_scores);
  options.perturb_below = 0.95;
  const DepthMap perturbed = RefineDepth(r.views[0], start, sources, options, &stats, nullptr, &perturbed_scores);
  // 153 of the 5628 scored pixels end under 0.95 without it, 2 with it (its planes are taken only where they
  // score better). This smooth texture scores nearly as well a little off the plane as on it, so the depths
  // here are as right with it as without (73% within 1% either way); what it does for the depth on rendered and
  // real scenes is in docs/BENCHMARKS.md ("Quality").
  const ScoreSummary a = SummarizeScores(plain_scores, 0.95f), b = SummarizeScores(perturbed_scores, 0.95f);
  EXPECT_EQ(plain_stats.perturbed, 0u);
  EXPECT_GT(stats.perturbed, 50u);
  EXPECT_EQ(a.scored, b.scored);
  EXPECT_GT(a.under, 100u);
  EXPECT_LT(b.under, a.under / 10);
  EXPECT_GT(b.mean, a.mean);
  EXPECT_NE(perturbed.data(), plain.data());
  EXPECT_GT(FractionWithin(perturbed, r.truth, 0.01, 5), FractionWithin(plain, r.truth, 0.01, 5) - 0.01);
  // The same maps on any number of threads: each pixel's draws depend on the pixel and the sweep only.
  options.num_threads = 3;
  EXPECT_EQ(RefineDepth(r.views[0], start, sources, options).data(), perturbed.data());
  // Where every plane already scores 0.95 or more (the slanted plane of the other tests, found by the local
  // search), nothing is perturbed.
  const PatchCase patch;
  const DepthMap close = Scaled(patch.r.truth, 1.003f);
  DepthRefinementStats close_stats;
  const DepthMap close_perturbed = RefineDepth(patch.r.views[0], close, patch.sources, options, &close_stats);
  options.perturb_below = 0.0;
  EXPECT_EQ(close_perturbed.data(), RefineDepth(patch.r.views[0], close, patch.sources, options).data());
  EXPECT_EQ(close_stats.perturbed, 0u);
}

TEST(DepthRefinement, PropagationNeedsOnlyOneSourceThatSeesTheSurface) {
  // The second source looks the other way (no window falls inside its image): the first one alone scores the
  // planes, as it does where one source's view of a surface is cut off by its frame.
  Rendered r = RenderSlantedPlane(3);
  const Eigen::Matrix3d turn(Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitY()));
  r.views[2].pose = Pose::FromRotation(turn * r.views[2].pose.R(), turn * r.views[2].pose.t);
  const std::vector<RefinementView> sources(r.views.begin() + 1, r.views.end());
  const DepthMap start = FarWithATruePatch(r.truth);
  DepthRefinementOptions options;
  options.num_threads = 2;
  options.propagation_iterations = 4;
  const DepthMap propagated = RefineDepth(r.views[0], start, sources, options);
  EXPECT_GT(FractionWithin(propagated, r.truth, 0.01, 5), 0.9);
}

TEST(DepthRefinement, OnlyActivePixelsMoveAndTheOthersLendThemTheirPlanes) {
  // The true patch (columns 46-51) lies outside the active pixels (columns 0-45): only its planes, lent across
  // the mask's edge, can bring the active part of the surface to its depth.
  const PatchCase patch;
  const Rendered& r = patch.r;
  const std::vector<RefinementView>& sources = patch.sources;
  const DepthMap& start = patch.start;
  Mask active(start.width(), start.height(), 0);
  for (int row = 0; row < start.height(); ++row) {
    for (int col = 0; col < 46; ++col) active.at(row, col) = 1;
  }
  DepthRefinementOptions options;
  options.num_threads = 2;
  options.propagation_iterations = 4;
  DepthRefinementStats stats;
  DepthMap scores;
  const DepthMap refined = RefineDepth(r.views[0], start, sources, options, &stats, &active, &scores);
  size_t active_total = 0, active_good = 0;
  for (int row = 0; row < start.height(); ++row) {
    for (int col = 0; col < start.width(); ++col) {
      if (active.at(row, col) == 0) {
        ASSERT_EQ(refined.at(row, col), start.at(row, col)) << row << ", " << col;
        continue;
      }
      if (row < 5 || col < 5 || row >= start.height() - 5) continue;
      ++active_total;
      active_good += std::abs(refined.at(row, col) - r.truth.at(row, col)) <= 0.01f * r.truth.at(row, col);
    }
  }
  EXPECT_GT(static_cast<double>(active_good) / active_total, 0.85);
  EXPECT_EQ(stats.pixels, static_cast<size_t>(46 * start.height()));
  // Scores: of the final planes where something was scored, nothing beyond the propagation's reach of the mask.
  EXPECT_GT(scores.at(36, 30), 0.7f);
  EXPECT_TRUE(std::isnan(scores.at(36, 70)));
  EXPECT_TRUE(std::isnan(scores.at(1, 30)));  // no full window at the border

  // Without a mask, every textured pixel's final plane has a score; the surface's confirm it highly.
  const DepthMap all = RefineDepth(r.views[0], start, sources, options, nullptr, nullptr, &scores);
  size_t scored = 0, high = 0;
  for (int row = 5; row < start.height() - 5; ++row) {
    for (int col = 5; col < start.width() - 5; ++col) {
      if (std::isnan(scores.at(row, col))) continue;
      ++scored;
      high += scores.at(row, col) > 0.7f;
    }
  }
  EXPECT_GT(scored, static_cast<size_t>((start.width() - 10) * (start.height() - 10)) * 9 / 10);
  EXPECT_GT(static_cast<double>(high) / scored, 0.9);
  // Asking for the scores changes nothing in the maps.
  EXPECT_EQ(all.data(), RefineDepth(r.views[0], start, sources, options).data());
}

TEST(DepthRefinement, PropagationMovesNothingWhereThePhotosCannotDecide) {
  Rendered r = RenderSlantedPlane(3);
  const DepthMap start = FarWithATruePatch(r.truth);
  for (RefinementView& view : r.views) std::fill(view.grey.begin(), view.grey.end(), 128.0f);
  const std::vector<RefinementView> sources(r.views.begin() + 1, r.views.end());
  DepthRefinementOptions options;
  options.propagation_iterations = 4;
  DepthRefinementStats stats;
  EXPECT_EQ(RefineDepth(r.views[0], start, sources, options, &stats).data(), start.data());
  EXPECT_EQ(stats.propagated, 0u);
}

TEST(DepthRefinement, PixelsWithoutDepthStayWithout) {
  const Rendered r = RenderSlantedPlane(2);
  DepthMap start = Scaled(r.truth, 1.005f);
  for (int col = 0; col < start.width(); ++col) start.at(30, col) = 0.0f;
  DepthRefinementOptions options;
  options.wide_hypotheses = 32;
  options.propagation_iterations = 2;
  const DepthMap refined = RefineDepth(r.views[0], start, {r.views[1]}, options);
  for (int col = 0; col < start.width(); ++col) EXPECT_EQ(refined.at(30, col), 0.0f);
}

TEST(DepthRefinement, StatsOfSeveralViewsAddUpFieldByField) {
  DepthRefinementStats a, b;
  a.pixels = 1, a.refined = 2, a.flat = 3, a.low_score = 4, a.range_edge = 5, a.wide = 6, a.propagated = 7;
  a.polished = 8, a.perturbed = 9, a.fallback = 10, a.seconds = 0.5;
  b = a;
  b += a;
  EXPECT_EQ(b.pixels, 2u);
  EXPECT_EQ(b.refined, 4u);
  EXPECT_EQ(b.flat, 6u);
  EXPECT_EQ(b.low_score, 8u);
  EXPECT_EQ(b.range_edge, 10u);
  EXPECT_EQ(b.wide, 12u);
  EXPECT_EQ(b.propagated, 14u);
  EXPECT_EQ(b.polished, 16u);
  EXPECT_EQ(b.perturbed, 18u);
  EXPECT_EQ(b.fallback, 20u);
  EXPECT_EQ(b.seconds, 1.0);
}

TEST(DepthRefinement, RejectsOptionsOutsideTheirRanges) {
  const auto check = [](void (*change)(DepthRefinementOptions*)) {
    DepthRefinementOptions options;
    change(&options);
    EXPECT_THROW(options.Check(), Error);
  };
  check([](DepthRefinementOptions* o) { o->num_hypotheses = 6; });
  check([](DepthRefinementOptions* o) { o->window_step = 0; });
  check([](DepthRefinementOptions* o) { o->window_radius = 0; });
  check([](DepthRefinementOptions* o) { o->relative_step = 0.2; });
  check([](DepthRefinementOptions* o) { o->min_ncc = 1.0; });
  check([](DepthRefinementOptions* o) { o->wide_hypotheses = 2; });
  check([](DepthRefinementOptions* o) { o->min_window_std = NAN; });
  check([](DepthRefinementOptions* o) { o->propagation_iterations = -1; });
  check([](DepthRefinementOptions* o) { o->propagation_iterations = 17; });
  check([](DepthRefinementOptions* o) { o->search_min_window_std = -1.0; });
  check([](DepthRefinementOptions* o) { o->bilateral_sigma_color = -1.0; });
  check([](DepthRefinementOptions* o) { o->perturb_below = 1.5; });
  check([](DepthRefinementOptions* o) { o->perturb_below = -0.1; });
  check([](DepthRefinementOptions* o) { o->bilateral_sigma_color = INFINITY; });
  DepthRefinementOptions ok;
  EXPECT_NO_THROW(ok.Check());
  // The wide search needs the reference's depth range.
  Rendered r = RenderSlantedPlane(2);
  r.views[0].depth_min = 0.0;
  ok.wide_hypotheses = 16;
  EXPECT_THROW(RefineDepth(r.views[0], r.truth, {r.views[1]}, ok), Error);
}

}  // namespace
}  // namespace network
}  // namespace mvs2
