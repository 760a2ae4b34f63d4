#include "pipelines/eval/depth.h"

#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <random>

#include <gtest/gtest.h>

#include "colmap_plugin/dense_io.h"
#include "core/error.h"
#include "pipelines/synth/render.h"
#include "pipelines/synth/writer.h"
#include "tests/test_util.h"

namespace fs = std::filesystem;

namespace mvs2 {
namespace eval {
namespace {

DepthMap RandomDepth(int w, int h) {
  DepthMap map(w, h);
  for (float& d : map.data()) d = static_cast<float>(test::Uniform(1.0, 5.0));
  return map;
}

std::string ErrorOf(const std::function<void()>& fn) {
  try {
    fn();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(EvalDepth, TruthAgainstItselfHasNoError) {
  const DepthMap gt = RandomDepth(40, 30);
  const DepthMetrics m = CompareDepthMaps(gt, gt, "self").Finish();
  EXPECT_EQ(m.num_valid, 1200u);
  EXPECT_EQ(m.abs_rel, 0);
  EXPECT_EQ(m.abs_diff, 0);
  EXPECT_EQ(m.sq_rel, 0);
  EXPECT_EQ(m.rmse, 0);
  EXPECT_EQ(m.rmse_log, 0);
  EXPECT_EQ(m.delta1, 1);
  EXPECT_EQ(m.completeness, 1);
}

TEST(EvalDepth, KnownErrorsGiveTheirMetrics) {
  DepthMap gt(4, 1), pred(4, 1);
  const float g[4] = {1, 2, 4, 2}, d[4] = {1.1f, 3.0f, 4, 0};  // the last pixel has no prediction
  for (int c = 0; c < 4; ++c) {
    gt.at(0, c) = g[c];
    pred.at(0, c) = d[c];
  }
  const DepthMetrics m = CompareDepthMaps(gt, pred, "known").Finish();
  ASSERT_EQ(m.num_valid, 3u);
  const double e0 = 1.1f - 1.0, e1 = 1.0;
  EXPECT_NEAR(m.abs_rel, (e0 / 1 + e1 / 2) / 3, 1e-7);
  EXPECT_NEAR(m.abs_diff, (e0 + e1) / 3, 1e-7);
  EXPECT_NEAR(m.sq_rel, (e0 * e0 + e1 * e1 / 2) / 3, 1e-7);
  EXPECT_NEAR(m.rmse, std::sqrt((e0 * e0 + e1 * e1) / 3), 1e-7);
  EXPECT_NEAR(m.rmse_log, std::sqrt((std::pow(std::log(1.1f), 2) + std::pow(std::log(1.5), 2)) / 3), 1e-6);
  EXPECT_NEAR(m.delta1, 2.0 / 3, 1e-12);  // ratio 1.5 fails 1.25 but passes 1.5625
  EXPECT_NEAR(m.delta2, 1.0, 1e-12);
  EXPECT_NEAR(m.completeness, 0.75, 1e-12);
}

TEST(EvalDepth, GaussianDepthNoiseGivesItsExpectedErrors) {
  const DepthMap gt(200, 200, 4.0f);
  DepthMap pred = gt;
  const double sigma = 0.05;
  std::normal_distribution<double> noise(0.0, sigma);
  for (float& d : pred.data()) d += static_cast<float>(noise(test::Rng()));
  const DepthMetrics m = CompareDepthMaps(gt, pred, "noisy").Finish();
  EXPECT_NEAR(m.abs_diff, sigma * std::sqrt(2.0 / M_PI), 0.02 * sigma);
  EXPECT_NEAR(m.abs_rel, sigma * std::sqrt(2.0 / M_PI) / 4.0, 0.02 * sigma / 4.0);
  EXPECT_NEAR(m.rmse, sigma, 0.02 * sigma);
  EXPECT_NEAR(m.sq_rel, sigma * sigma / 4.0, 0.05 * sigma * sigma / 4.0);
  EXPECT_EQ(m.delta1, 1.0);  // 0.05 of 4 is far inside 1.25
}

TEST(EvalDepth, PredictionAtHalfResolutionUsesScaledGroundTruth) {
  const DepthMap gt = RandomDepth(64, 48);
  DepthMap half(32, 24);
  // Half-resolution pixel (c, r) samples the image point (c, r) of the half-size camera (COLMAP's dense
  // convention, core/depth_geometry.h), which is the point (2c, 2r) of the full-size one: pixel (2c, 2r).
  for (int r = 0; r < 24; ++r)
    for (int c = 0; c < 32; ++c) half.at(r, c) = gt.at(2 * r, 2 * c);
  const DepthMetrics m = CompareDepthMaps(gt, half, "half").Finish();
  EXPECT_EQ(m.num_valid, 32u * 24);
  EXPECT_EQ(m.abs_diff, 0);
  // COLMAP rounds sizes: 641x481 scaled by 0.5 is 321x241 (or 320x240); both are fine.
  EXPECT_NO_THROW(ResampleDepth(RandomDepth(641, 481), 321, 241, "rounded"));
  EXPECT_NO_THROW(ResampleDepth(RandomDepth(641, 481), 320, 240, "rounded"));
  const std::string message = ErrorOf([&] { CompareDepthMaps(gt, RandomDepth(32, 30), "pred.bin"); });
  EXPECT_NE(message.find("pred.bin: size mismatch"), std::string::npos) << message;
}

class EvalDepthFiles : public ::testing::Test {
 protected:
  void SetUp() override {
    synth::SynthOptions o;
    o.num_views = 3;
    o.width = 64;
    o.height = 48;
    o.supersample = 1;
    o.num_sparse_points = 300;
    o.num_gt_points = 0;
    o.occlusion_neighbors = 0;
    o.verbose = false;
    result_ = synth::RenderScene(o);
    synth::WriteSynthScene(result_, dir_ / "gt");
    fs::create_directories(dir_ / "ws/stereo/depth_maps");
  }
  std::string PredPath(int v) const {
    return dir_ / ("ws/stereo/depth_maps/" + result_.views[v].view.name + ".geometric.bin");
  }
  test::TempDir dir_;
  synth::SynthResult result_;
};

TEST_F(EvalDepthFiles, ScoresAWorkspaceAndPoolsViews) {
  for (int v = 0; v < 3; ++v) {
    DepthMap pred = result_.views[v].depth;
    if (v == 2) {
      for (float& d : pred.data()) d *= 1.1f;
    }
    colmap::WriteDepthMap(PredPath(v), pred);
  }
  const DepthEvalResult r = EvaluateDepth(dir_ / "gt", dir_ / "ws", DepthEvalOptions());
  ASSERT_EQ(r.names.size(), 3u);
  EXPECT_EQ(r.per_view[0].abs_rel, 0);
  EXPECT_NEAR(r.per_view[2].abs_rel, 0.1, 1e-6);
  const double n0 = r.per_view[0].num_valid, n2 = r.per_view[2].num_valid, n1 = r.per_view[1].num_valid;
  EXPECT_NEAR(r.overall.abs_rel, 0.1 * n2 / (n0 + n1 + n2), 1e-6);
  EXPECT_EQ(r.overall.completeness, 1.0);
  EXPECT_NE(FormatDepthTable(r).find("overall"), std::string::npos);
  EXPECT_NE(DepthEvalJson(r).find("\"abs_rel\": 0,"), std::string::npos);
}

TEST_F(EvalDepthFiles, MissingMapsFailOrAreSkippedAndCounted) {
  colmap::WriteDepthMap(PredPath(0), result_.views[0].depth);
  const std::string message = ErrorOf([&] { EvaluateDepth(dir_ / "gt", dir_ / "ws", DepthEvalOptions()); });
  EXPECT_NE(message.find("missing predicted depth map"), std::string::npos) << message;
  EXPECT_NE(message.find("0002.png.geometric.bin"), std::string::npos) << message;
  DepthEvalOptions skip;
  skip.skip_missing = true;
  const DepthEvalResult r = EvaluateDepth(dir_ / "gt", dir_ / "ws", skip);
  EXPECT_EQ(r.names.size(), 1u);
  EXPECT_EQ(r.skipped.size(), 2u);
  DepthEvalOptions photometric;
  photometric.type = "photometric";
  EXPECT_NE(ErrorOf([&] { EvaluateDepth(dir_ / "gt", dir_ / "ws", photometric); }).find("photometric"), std::string::npos);
  photometric.type = "fancy";
  EXPECT_NE(ErrorOf([&] { photometric.Check(); }).find("'fancy'"), std::string::npos);
  EXPECT_NE(ErrorOf([&] { EvaluateDepth(dir_ / "nowhere", dir_ / "ws", DepthEvalOptions()); }).find("gt/depth"),
            std::string::npos);
}

TEST_F(EvalDepthFiles, SizeMismatchAndCorruptMapsAreErrors) {
  for (int v = 0; v < 3; ++v) colmap::WriteDepthMap(PredPath(v), DepthMap(64, 40, 1.0f));
  const std::string message = ErrorOf([&] { EvaluateDepth(dir_ / "gt", dir_ / "ws", DepthEvalOptions()); });
  EXPECT_NE(message.find("size mismatch"), std::string::npos) << message;
  {
    std::ofstream out(PredPath(0), std::ios::binary | std::ios::trunc);
    out << "64&48&1&abc";
  }
  EXPECT_NE(ErrorOf([&] { EvaluateDepth(dir_ / "gt", dir_ / "ws", DepthEvalOptions()); }).find("0001.png.geometric.bin"),
            std::string::npos);
}

}  // namespace
}  // namespace eval
}  // namespace mvs2
