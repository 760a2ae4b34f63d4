#include "fusion/point_filters.h"

#include <gtest/gtest.h>

#include "core/error.h"
#include "tests/test_util.h"

namespace mvs2 {
namespace fusion {
namespace {

FusedPoint MakePoint(float x, float y, float z, uint32_t view) {
  FusedPoint p;
  p.xyz = Eigen::Vector3f(x, y, z);
  p.normal = Eigen::Vector3f(0, 0, 1);
  p.rgb << 100, 150, 200;
  p.visibility = {view};
  return p;
}

// A dense 1 x 1 plane grid with a few far outliers.
std::vector<FusedPoint> PlaneWithOutliers() {
  std::vector<FusedPoint> points;
  for (int i = 0; i < 50; ++i)
    for (int j = 0; j < 50; ++j) points.push_back(MakePoint(i / 50.0f, j / 50.0f, 0, (i + j) % 4));
  points.push_back(MakePoint(0.5f, 0.5f, 3, 9));
  points.push_back(MakePoint(-4, 0.5f, 0, 9));
  return points;
}

TEST(PointFilters, StatisticalOutlierRemovalDropsFarPoints) {
  const auto points = PlaneWithOutliers();
  const auto kept = RemoveStatisticalOutliers(PointCloud::FromPoints(points), 8, 2.0).ToPoints();
  EXPECT_EQ(kept.size(), 2500u);
  for (const FusedPoint& p : kept) {
    EXPECT_EQ(p.xyz.z(), 0);
    EXPECT_NE(p.visibility[0], 9u);
  }
}

TEST(PointFilters, VoxelGridAveragesAttributesAndMergesVisibility) {
  std::vector<FusedPoint> points = {MakePoint(0.01f, 0.01f, 0.01f, 2), MakePoint(0.03f, 0.02f, 0.01f, 0),
                                    MakePoint(0.51f, 0.01f, 0.01f, 1)};
  points[1].rgb << 200, 50, 0;
  const auto merged = VoxelDownsample(PointCloud::FromPoints(points), 0.1).ToPoints();
  ASSERT_EQ(merged.size(), 2u);
  const FusedPoint& a = merged[0].visibility.size() == 2 ? merged[0] : merged[1];
  EXPECT_EQ(a.visibility, (std::vector<uint32_t>{0, 2}));
  EXPECT_NEAR(a.xyz.x(), 0.02f, 1e-6);
  EXPECT_EQ(a.rgb[0], 150);
  EXPECT_EQ(a.rgb[1], 100);
  EXPECT_EQ(a.rgb[2], 100);
  EXPECT_NEAR(a.normal.norm(), 1, 1e-6);
  // Down-sampling the plane to 0.1 voxels leaves about 10 x 10 points.
  const auto coarse = VoxelDownsample(PointCloud::FromPoints(PlaneWithOutliers()), 0.1);
  EXPECT_GE(coarse.size(), 100u);
  EXPECT_LE(coarse.size(), 121u + 2);
  EXPECT_THROW(VoxelDownsample(PointCloud::FromPoints(PlaneWithOutliers()), 1e-9), Error);
}

TEST(PointCloud, FlatArraysRoundTripThroughPoints) {
  std::vector<FusedPoint> points = {MakePoint(1, 2, 3, 4), MakePoint(5, 6, 7, 0), MakePoint(8, 9, 10, 2)};
  points[1].visibility = {};
  points[2].visibility = {1, 3, 7};
  const PointCloud cloud = PointCloud::FromPoints(points);
  cloud.CheckConsistent();
  ASSERT_EQ(cloud.size(), 3u);
  EXPECT_EQ(cloud.visibility, (std::vector<uint32_t>{4, 1, 3, 7}));
  EXPECT_EQ(cloud.visibility_offsets, (std::vector<size_t>{0, 1, 1, 4}));
  EXPECT_EQ(cloud.NumViews(2), 3u);
  const std::vector<FusedPoint> back = cloud.ToPoints();
  for (size_t i = 0; i < points.size(); ++i) {
    EXPECT_EQ(back[i].xyz, points[i].xyz);
    EXPECT_EQ(back[i].normal, points[i].normal);
    EXPECT_EQ(back[i].rgb, points[i].rgb);
    EXPECT_EQ(back[i].visibility, points[i].visibility);
  }
  PointCloud broken = cloud;
  broken.visibility.pop_back();
  EXPECT_THROW(broken.CheckConsistent(), Error);
}

TEST(PointFilters, CropAndCombined) {
  PointFilterOptions options;
  EXPECT_FALSE(options.Enabled());
  options.bounding_box = Eigen::AlignedBox3d(Eigen::Vector3d(-1, -1, -1), Eigen::Vector3d(0.5, 2, 1));
  options.voxel_size = 0.2;
  EXPECT_TRUE(options.Enabled());
  const auto out = FilterPoints(PointCloud::FromPoints(PlaneWithOutliers()), options).ToPoints();
  EXPECT_GT(out.size(), 10u);
  for (const FusedPoint& p : out) EXPECT_LE(p.xyz.x(), 0.5);
  options.sor_std_ratio = -1;
  EXPECT_THROW(FilterPoints(PointCloud::FromPoints(PlaneWithOutliers()), options), Error);
}

}  // namespace
}  // namespace fusion
}  // namespace mvs2
