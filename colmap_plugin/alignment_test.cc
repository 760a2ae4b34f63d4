#include "colmap_plugin/alignment.h"

#include <Eigen/Geometry>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/error.h"
#include "tests/test_util.h"

namespace mvs2 {
namespace colmap {
namespace {

TEST(AlignmentTest, RecoversSimilarityDespiteOutliers) {
  const Eigen::Matrix3d R = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, -0.5).normalized()).toRotationMatrix();
  const double scale = 0.137;
  const Eigen::Vector3d t(0.3, -1.2, 4.0);
  std::vector<Eigen::Vector3d> source, target;
  for (int i = 0; i < 30; ++i) {
    const Eigen::Vector3d x(test::Uniform(-3, 3), test::Uniform(-3, 3), test::Uniform(-3, 3));
    source.push_back(x);
    target.push_back(scale * R * x + t);
  }
  // Three gross outliers: least squares (the Umeyama start) is pulled, the robust fit is not.
  for (int i = 0; i < 3; ++i) target[i] += Eigen::Vector3d(0.5, -0.4, 0.3);
  const AlignmentResult result = AlignSimilarity(source, target);
  // The Cauchy loss leaves the outliers a pull of order loss_scale^2 / residual: about 1e-5 here, against
  // some 0.05 for plain least squares.
  EXPECT_NEAR(result.transform.scale, scale, 1e-4 * scale);
  EXPECT_LT((result.transform.R - R).norm(), 1e-4);
  EXPECT_LT((result.transform.t - t).norm(), 1e-4);
  for (int i = 3; i < 30; ++i) EXPECT_LT(result.residuals[i], 1e-4);
  EXPECT_GT(result.residuals[0], 0.5);
}

TEST(AlignmentTest, BadInput) {
  std::vector<Eigen::Vector3d> line = {{0, 0, 0}, {1, 1, 1}, {2, 2, 2}, {3, 3, 3}};
  EXPECT_THAT([&] { AlignSimilarity(line, line); }, ::testing::ThrowsMessage<Error>(::testing::HasSubstr("collinear")));
  EXPECT_THROW(AlignSimilarity({{0, 0, 0}}, {{0, 0, 0}}), Error);
  EXPECT_THROW(AlignSimilarity(line, {{0, 0, 0}}), Error);
}

}  // namespace
}  // namespace colmap
}  // namespace mvs2
