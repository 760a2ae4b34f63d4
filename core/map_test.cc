#include "core/map.h"

#include <gtest/gtest.h>

namespace mvs2 {
namespace {

TEST(FloatMap, PlanarLayoutMatchesColmap) {
  NormalMap normals(4, 3);
  normals.set_normal(2, 1, Eigen::Vector3f(0.1f, 0.2f, -0.9f));
  // value(row, col, ch) at ch * W * H + row * W + col
  EXPECT_EQ(normals.data()[0 * 12 + 2 * 4 + 1], 0.1f);
  EXPECT_EQ(normals.data()[1 * 12 + 2 * 4 + 1], 0.2f);
  EXPECT_EQ(normals.data()[2 * 12 + 2 * 4 + 1], -0.9f);
  EXPECT_TRUE(normals.normal(2, 1).isApprox(Eigen::Vector3f(0.1f, 0.2f, -0.9f)));
}

TEST(FloatMap, ValidityAndBounds) {
  DepthMap depth(5, 2);
  EXPECT_EQ(depth.CountValid(), 0u);
  depth.at(1, 4) = 2.5f;
  depth.at(0, 0) = -1.0f;  // negative depth is invalid, as in COLMAP
  EXPECT_EQ(depth.CountValid(), 1u);
  EXPECT_TRUE(depth.IsValid(1, 4));
  EXPECT_FALSE(depth.IsValid(0, 0));
  EXPECT_TRUE(depth.InBounds(1, 4));
  EXPECT_FALSE(depth.InBounds(2, 0));
  EXPECT_FALSE(depth.InBounds(0, -1));
  NormalMap normals(2, 2);
  normals.at(0, 1, 2) = -1;
  EXPECT_EQ(normals.CountValid(), 1u);
  EXPECT_THROW(DepthMap(-1, 2), Error);
}

}  // namespace
}  // namespace mvs2
