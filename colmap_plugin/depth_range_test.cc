#include "colmap_plugin/depth_range.h"

#include <sstream>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "colmap_plugin/sparse_model.h"
#include "colmap_plugin/testing.h"
#include "core/error.h"
#include "tests/test_util.h"

namespace mvs2 {
namespace colmap {
namespace {

using ::testing::HasSubstr;

TEST(DepthRangeTest, Percentile) {
  std::vector<double> v = {5, 1, 4, 2, 3};
  EXPECT_DOUBLE_EQ(Percentile(&v, 0), 1);
  EXPECT_DOUBLE_EQ(Percentile(&v, 100), 5);
  EXPECT_DOUBLE_EQ(Percentile(&v, 50), 3);
  EXPECT_DOUBLE_EQ(Percentile(&v, 12.5), 1.5);
}

TEST(DepthRangeTest, RangesCoverTheObservedPointsRobustly) {
  testing::RingSceneOptions scene;
  scene.num_images = 8;
  scene.num_points = 500;
  const Reconstruction model = testing::MakeRingScene(scene);
  DepthRangeOptions options;
  options.low_percentile = 0;
  options.high_percentile = 100;
  options.margin = 0.05;
  const std::vector<DepthRange> ranges = ComputeDepthRanges(model, options);
  ASSERT_EQ(ranges.size(), 8u);
  const double distance = std::hypot(scene.radius, scene.height_above);
  for (size_t i = 0; i < ranges.size(); ++i) {
    // Exact min/max over the observed points, widened by 5%.
    double zmin = 1e9, zmax = 0;
    for (const Point2D& p : model.images[i].points2D) {
      if (!p.HasPoint3D()) continue;
      const double z = model.images[i].pose.apply(model.points3D[p.point3D_id - 1].xyz).z();
      zmin = std::min(zmin, z);
      zmax = std::max(zmax, z);
    }
    EXPECT_EQ(ranges[i].source, DepthRange::Source::kObserved);
    EXPECT_NEAR(ranges[i].depth_min, 0.95 * zmin, 1e-12);
    EXPECT_NEAR(ranges[i].depth_max, 1.05 * zmax, 1e-12);
    // The ball of points sits between distance - r and distance + r.
    EXPECT_GT(ranges[i].depth_min, 0.95 * (distance - scene.point_radius) - 1e-9);
    EXPECT_LT(ranges[i].depth_max, 1.05 * (distance + scene.point_radius) + 1e-9);
  }
}

TEST(DepthRangeTest, OutliersAreCutByPercentiles) {
  testing::RingSceneOptions scene;
  scene.num_images = 6;
  scene.num_points = 400;
  Reconstruction model = testing::MakeRingScene(scene);
  // Move two observed points far behind: a min/max range would stretch to them, 1-99% does not.
  for (int k = 0; k < 2; ++k) model.points3D[k].xyz *= 40.0;
  const std::vector<DepthRange> ranges = ComputeDepthRanges(model, DepthRangeOptions());
  const double distance = std::hypot(scene.radius, scene.height_above);
  for (const DepthRange& range : ranges) EXPECT_LT(range.depth_max, 1.1 * (distance + scene.point_radius) + 1e-9);
}

// A model read without 2D points takes its observations from the tracks: the same ranges to the bit, in a
// scene where some images fall back.
TEST(DepthRangeTest, TracksGiveTheRangesOfThe2DPoints) {
  testing::RingSceneOptions scene;
  scene.num_images = 8;
  Reconstruction model = testing::MakeRingScene(scene);
  // One image that observes fewer than min_num_points (fallback 1).
  std::vector<Point2D>& few = model.images[3].points2D;
  for (size_t k = 5; k < few.size(); ++k) {
    for (Point3D& point : model.points3D) {
      if (point.point3D_id != few[k].point3D_id) continue;
      std::vector<TrackElement> kept;
      for (const TrackElement& e : point.track)
        if (!(e.image_id == model.images[3].image_id && e.point2D_idx == k)) kept.push_back(e);
      point.track = kept;
    }
    few[k].point3D_id = kInvalidPoint3DId;
  }
  // Points seen by a single image are dropped by nothing above; keep the model valid.
  std::vector<Point3D> points;
  for (const Point3D& point : model.points3D)
    if (!point.track.empty()) points.push_back(point);
  model.points3D = points;
  ASSERT_NO_THROW(model.Check("test"));
  test::TempDir dir;
  WriteSparseModel(model, dir.path(), ModelFormat::kBinary);
  SparseModelReadOptions without;
  without.points2D = false;
  const Reconstruction lean = ReadSparseModel(dir.path(), without);
  std::vector<std::string> full_warnings, lean_warnings;
  const std::vector<DepthRange> full = ComputeDepthRanges(model, DepthRangeOptions(), nullptr, &full_warnings);
  const std::vector<DepthRange> from_tracks = ComputeDepthRanges(lean, DepthRangeOptions(), nullptr, &lean_warnings);
  ASSERT_EQ(from_tracks.size(), full.size());
  for (size_t i = 0; i < full.size(); ++i) {
    EXPECT_EQ(from_tracks[i].depth_min, full[i].depth_min) << i;
    EXPECT_EQ(from_tracks[i].depth_max, full[i].depth_max) << i;
    EXPECT_EQ(from_tracks[i].num_points, full[i].num_points) << i;
    EXPECT_EQ(from_tracks[i].source, full[i].source) << i;
  }
  EXPECT_EQ(full[3].source, DepthRange::Source::kProjected);
  EXPECT_EQ(lean_warnings, full_warnings);
}

TEST(DepthRangeTest, FallbacksWarn) {
  testing::RingSceneOptions scene;
  scene.num_images = 6;
  Reconstruction model = testing::MakeRingScene(scene);
  // An image that looks at the scene but observes nothing, and one that looks away from it.
  Image blind = model.images[0];
  blind.image_id = 100;
  blind.name = "blind.png";
  blind.points2D.clear();
  Image away = blind;
  away.image_id = 101;
  away.name = "away.png";
  away.pose = Pose::LookAt(Eigen::Vector3d(2, 0, 0), Eigen::Vector3d(4, 0, 0), Eigen::Vector3d(0, 0, 1));
  model.images.push_back(blind);
  model.images.push_back(away);
  std::ostringstream log;
  std::vector<std::string> warnings;
  const std::vector<DepthRange> ranges = ComputeDepthRanges(model, DepthRangeOptions(), &log, &warnings);
  ASSERT_EQ(warnings.size(), 2u);
  EXPECT_THAT(warnings[0], HasSubstr("'blind.png' observes 0 sparse points"));
  EXPECT_THAT(warnings[1], HasSubstr("'away.png'"));
  EXPECT_THAT(log.str(), HasSubstr("warning: image 'blind.png'"));
  EXPECT_EQ(ranges[6].source, DepthRange::Source::kProjected);
  // Projected points are the very ones image 0 observes: the same range.
  EXPECT_NEAR(ranges[6].depth_min, ranges[0].depth_min, 1e-12);
  EXPECT_NEAR(ranges[6].depth_max, ranges[0].depth_max, 1e-12);
  EXPECT_EQ(ranges[7].source, DepthRange::Source::kOtherViews);
  double lo = 1e9, hi = 0;
  for (int i = 0; i < 7; ++i) lo = std::min(lo, ranges[i].depth_min), hi = std::max(hi, ranges[i].depth_max);
  EXPECT_EQ(ranges[7].depth_min, lo);
  EXPECT_EQ(ranges[7].depth_max, hi);
  // ViewSet interface.
  ViewSet views = ToViewSet(model);
  SetDepthRanges(model, DepthRangeOptions(), &views);
  EXPECT_EQ(views[3].depth_min, ranges[3].depth_min);
  EXPECT_TRUE(views[7].HasDepthRange());
}

TEST(DepthRangeTest, NoPointsAnywhereIsAnError) {
  Reconstruction model;
  model.cameras.emplace(1, Camera::Pinhole(100, 100, 100, 100, 50, 50));
  Image image;
  image.image_id = 1;
  image.name = "a.png";
  image.camera_id = 1;
  model.images.push_back(image);
  EXPECT_THAT([&] { ComputeDepthRanges(model, DepthRangeOptions()); },
              ::testing::ThrowsMessage<Error>(HasSubstr("cannot derive any depth range")));
  DepthRangeOptions bad;
  bad.low_percentile = 60;
  bad.high_percentile = 40;
  EXPECT_THAT([&] { bad.Check(); }, ::testing::ThrowsMessage<Error>(HasSubstr("low_percentile 60")));
}

}  // namespace
}  // namespace colmap
}  // namespace mvs2
