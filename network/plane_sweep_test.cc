#include "network/plane_sweep.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <ctime>
#include <iostream>
#include <vector>

#include <gtest/gtest.h>

#include "core/camera.h"
#include "core/error.h"
#include "network/testing_scene.h"

namespace mvs2 {
namespace network {
namespace {

struct Group {
  std::vector<View> views;
  std::vector<RgbImage> images;
  std::vector<test::SyntheticView> rendered;
};

Group SlantedPlaneGroup(int width, int height, double texture_scale = 4.0) {
  Group group;
  test::SyntheticScene scene = test::SlantedPlaneScene();
  // Periods of a few pixels at 96x72: a smooth texture is close to linear inside a window, and ZNCC cannot
  // tell a linear ramp from its shifted copy.
  scene.texture_scale = texture_scale;
  const auto cameras = test::CameraRow(3, width, height, 1.0);
  for (int k = 0; k < 3; ++k) {
    group.rendered.push_back(
        test::RenderView(scene, cameras[k].first, cameras[k].second, "v" + std::to_string(k) + ".png", 3, 8));
    // The renderer samples pixel centres (col + 0.5, row + 0.5); the maps' convention reads image pixel
    // (col, row) as camera point (col, row). The same images described by a camera shifted by half a pixel
    // make the two agree, so the rendered depth is the exact answer at every map pixel.
    View view = group.rendered.back().view;
    const Camera& c = view.camera;
    view.camera = Camera::Pinhole(c.width(), c.height(), c.fx(), c.fy(), c.cx() - 0.5, c.cy() - 0.5);
    group.views.push_back(view);
    group.images.push_back(group.rendered.back().rgb);
  }
  return group;
}

struct Errors {
  double coverage = 0, mean_relative = 0, within_2_percent = 0;
};

// Against the rendered depth, over the pixels at least `margin` from the border.
Errors Compare(const DepthMap& depth, const DepthMap& truth, int margin) {
  Errors e;
  int total = 0, estimated = 0, close = 0;
  double sum = 0;
  for (int r = margin; r < truth.height() - margin; ++r) {
    for (int c = margin; c < truth.width() - margin; ++c) {
      if (truth.at(r, c) <= 0) continue;
      ++total;
      if (depth.at(r, c) <= 0) continue;
      ++estimated;
      const double rel = std::abs(depth.at(r, c) - truth.at(r, c)) / truth.at(r, c);
      sum += rel;
      close += rel < 0.02;
    }
  }
  e.coverage = static_cast<double>(estimated) / std::max(total, 1);
  e.mean_relative = sum / std::max(estimated, 1);
  e.within_2_percent = static_cast<double>(close) / std::max(estimated, 1);
  return e;
}

TEST(PlaneSweepTest, RecoversASlantedTexturedPlane) {
  const Group group = SlantedPlaneGroup(96, 72);
  PlaneSweepOptions options;
  options.num_depths = 64;
  const PlaneSweepDepth sweep = PlaneSweepReference(group.views, group.images, 1, {0, 2}, options);
  ASSERT_EQ(sweep.depth.width(), 96);
  ASSERT_EQ(sweep.depth.height(), 72);
  const Errors refined = Compare(sweep.depth, group.rendered[1].depth, 4);
  std::cout << "plane sweep: coverage " << refined.coverage << ", mean relative error " << refined.mean_relative
            << ", within 2% " << refined.within_2_percent << std::endl;
  EXPECT_GT(refined.coverage, 0.9);
  EXPECT_LT(refined.mean_relative, 0.01);  // the plane spacing is 5 / 63 = about 1.6% of the mean depth
  EXPECT_GT(refined.within_2_percent, 0.95);
  // The parabola fit beats plain winner-take-all.
  options.subpixel = false;
  const Errors wta = Compare(PlaneSweepReference(group.views, group.images, 1, {0, 2}, options).depth,
                             group.rendered[1].depth, 4);
  EXPECT_LT(refined.mean_relative, wta.mean_relative);
  // Wrong poses find no consistent plane: the same sweep with a source's image swapped with the reference's.
  std::vector<RgbImage> swapped = group.images;
  std::swap(swapped[0], swapped[2]);
  const Errors bad = Compare(PlaneSweepReference(group.views, swapped, 1, {0, 2}, options).depth,
                             group.rendered[1].depth, 4);
  EXPECT_GT(bad.mean_relative, 3 * refined.mean_relative);
}

TEST(PlaneSweepTest, GroupAndHalfResolution) {
  const Group group = SlantedPlaneGroup(96, 72, 2.0);  // half the frequency at half the size
  PlaneSweepOptions options;
  options.num_depths = 48;
  options.downscale = 2;
  options.window = 5;
  // The outer views see strips no other view sees; there the best plane is a poor match of some wrong
  // plane that a source happens to see: the cost threshold removes it.
  options.max_cost = 0.3;
  const std::vector<PlaneSweepDepth> depths = PlaneSweepGroup(group.views, group.images, options);
  ASSERT_EQ(depths.size(), 3u);
  for (int k = 0; k < 3; ++k) {
    ASSERT_EQ(depths[k].depth.width(), 48);
    ASSERT_EQ(depths[k].depth.height(), 36);
    // Half-size map pixel (c, r) samples full-size map pixel (2c, 2r).
    const DepthMap& full = group.rendered[k].depth;
    DepthMap truth(48, 36);
    for (int r = 0; r < 36; ++r)
      for (int c = 0; c < 48; ++c) truth.at(r, c) = full.at(2 * r, 2 * c);
    const Errors e = Compare(depths[k].depth, truth, 3);
    EXPECT_GT(e.coverage, 0.8) << "view " << k;
    std::cout << "half size, view " << k << ": coverage " << e.coverage << ", mean relative error "
              << e.mean_relative << std::endl;
    EXPECT_LT(e.mean_relative, 0.01) << "view " << k;
  }
}

TEST(PlaneSweepTest, BadInputIsNamed) {
  Group group = SlantedPlaneGroup(64, 48);
  PlaneSweepOptions options;
  options.window = 4;
  EXPECT_THROW(options.Check(), Error);
  group.views[1].depth_min = 0;
  try {
    PlaneSweepReference(group.views, group.images, 1, {0, 2}, PlaneSweepOptions());
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("v1.png"), std::string::npos) << e.what();
  }
  EXPECT_THROW(PlaneSweepReference(group.views, group.images, 0, {0}, PlaneSweepOptions()), Error);
}

// Speed at 640x480, D = 64, two sources; MVS2_PLANE_SWEEP_BENCH=1 runs it.
TEST(PlaneSweepTest, Timing640x480) {
  if (!std::getenv("MVS2_PLANE_SWEEP_BENCH")) GTEST_SKIP() << "set MVS2_PLANE_SWEEP_BENCH=1 to time 640x480, D=64";
  const Group group = SlantedPlaneGroup(640, 480);
  for (const int downscale : {1, 2}) {
    PlaneSweepOptions options;
    options.num_depths = 64;
    options.downscale = downscale;
    for (int run = 0; run < 2; ++run) {
      const auto start = std::chrono::steady_clock::now();
      const std::clock_t cpu_start = std::clock();
      const PlaneSweepDepth sweep = PlaneSweepReference(group.views, group.images, 1, {0, 2}, options);
      const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      const double cpu_seconds = static_cast<double>(std::clock() - cpu_start) / CLOCKS_PER_SEC;
      DepthMap truth = group.rendered[1].depth;
      if (downscale == 2) {
        DepthMap half(320, 240);
        for (int r = 0; r < 240; ++r)
          for (int c = 0; c < 320; ++c) half.at(r, c) = truth.at(2 * r, 2 * c);
        truth = half;
      }
      const Errors e = Compare(sweep.depth, truth, 4);
      std::cout << "640x480 D=64 downscale " << downscale << ": " << seconds << " s wall, " << cpu_seconds
                << " s CPU, coverage " << e.coverage << ", mean relative error " << e.mean_relative << std::endl;
    }
  }
}

}  // namespace
}  // namespace network
}  // namespace mvs2
