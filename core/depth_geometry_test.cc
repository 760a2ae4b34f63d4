#include "core/depth_geometry.h"

#include <gtest/gtest.h>

#include "core/error.h"

namespace mvs2 {
namespace {

// Exact depth of the plane n . X = d (camera frame) seen by a pinhole camera.
DepthMap PlaneDepth(const Camera& cam, const Eigen::Vector3d& n, double d) {
  DepthMap depth(cam.width(), cam.height());
  for (int r = 0; r < cam.height(); ++r)
    for (int c = 0; c < cam.width(); ++c) {
      const Eigen::Vector3d ray = cam.ray(MapPixelToImagePoint(r, c));
      depth.at(r, c) = static_cast<float>(d / n.dot(ray));
    }
  return depth;
}

TEST(NormalsFromDepth, TiltedPlaneGivesItsNormalFacingTheCamera) {
  const Camera cam = Camera::Pinhole(40, 30, 35, 35, 20, 15);
  const Eigen::Vector3d n = Eigen::Vector3d(0.3, -0.2, 1.0).normalized();
  const NormalMap normals = NormalsFromDepth(PlaneDepth(cam, n, 2.0), cam);
  for (int r = 0; r < 30; r += 3)
    for (int c = 0; c < 40; c += 3) {
      // The plane's normal that faces the camera (at the origin) is -n.
      EXPECT_LT((normals.normal(r, c).cast<double>() + n).norm(), 1e-4) << r << "," << c;
    }
}

TEST(NormalsFromDepth, AWiderStrideAveragesOutPixelNoise) {
  const Camera cam = Camera::Pinhole(40, 30, 35, 35, 20, 15);
  const Eigen::Vector3d n = Eigen::Vector3d(0.3, -0.2, 1.0).normalized();
  DepthMap depth = PlaneDepth(cam, n, 2.0);
  // +-0.3% of alternating noise, as a per-pixel refinement leaves it.
  for (int r = 0; r < 30; ++r)
    for (int c = 0; c < 40; ++c) depth.at(r, c) *= 1.0f + 0.003f * (((r * 7 + c * 13) % 5) - 2) / 2.0f;
  auto mean_error = [&](int stride) {
    const NormalMap normals = NormalsFromDepth(depth, cam, 0.05, stride);
    double sum = 0.0;
    int count = 0;
    for (int r = 4; r < 26; ++r)
      for (int c = 4; c < 36; ++c, ++count) sum += (normals.normal(r, c).cast<double>() + n).norm();
    return sum / count;
  };
  EXPECT_LT(mean_error(3), 0.6 * mean_error(1));
  EXPECT_LT(mean_error(3), 0.04);
  EXPECT_THROW(NormalsFromDepth(depth, cam, 0.05, 0), Error);
}

TEST(NormalsFromDepth, InvalidPixelsAndDiscontinuitiesGetNoNormal) {
  const Camera cam = Camera::Pinhole(20, 20, 20, 20, 10, 10);
  DepthMap depth(20, 20, 2.0f);
  depth.at(5, 5) = 0;
  for (int r = 0; r < 20; ++r) depth.at(r, 15) = 4.0f;  // an isolated far column: no usable x neighbours
  const NormalMap normals = NormalsFromDepth(depth, cam);
  EXPECT_FALSE(normals.IsValid(5, 5));
  EXPECT_FALSE(normals.IsValid(3, 15));
  EXPECT_TRUE(normals.IsValid(5, 6));  // one-sided difference next to the hole
  EXPECT_TRUE(normals.IsValid(3, 14));  // one-sided next to the jump
}

TEST(NormalsFromDepth, EqualsBackProjectedDifferencesOnAnyNumberOfThreads) {
  // The same normals bit for bit on 1, 3 and all cores, and equal to the central difference of
  // BackProjectPixel's points (the definition), on a noisy curved map with holes.
  const Camera cam = Camera::Pinhole(37, 23, 30, 31, 18.5, 11);
  DepthMap depth(37, 23);
  for (int r = 0; r < 23; ++r)
    for (int c = 0; c < 37; ++c)
      depth.at(r, c) = (r * 5 + c * 3) % 17 == 0 ? 0.0f : 2.0f + 0.002f * (r - 11) * (r - 11) + 0.003f * ((r * c) % 7);
  const NormalMap one = NormalsFromDepth(depth, cam, 0.05, 2, 1);
  for (const int threads : {3, -1}) {
    const NormalMap many = NormalsFromDepth(depth, cam, 0.05, 2, threads);
    for (int r = 0; r < 23; ++r)
      for (int c = 0; c < 37; ++c) ASSERT_EQ(one.normal(r, c), many.normal(r, c)) << r << "," << c << ", " << threads;
  }
  int checked = 0;
  for (int r = 2; r < 21; ++r)
    for (int c = 2; c < 35; ++c) {
      const bool all = depth.IsValid(r, c) && depth.IsValid(r, c - 2) && depth.IsValid(r, c + 2) &&
                       depth.IsValid(r - 2, c) && depth.IsValid(r + 2, c);
      if (!all) continue;
      const Eigen::Vector3d tx = BackProjectPixel(cam, depth, r, c + 2) - BackProjectPixel(cam, depth, r, c - 2);
      const Eigen::Vector3d ty = BackProjectPixel(cam, depth, r + 2, c) - BackProjectPixel(cam, depth, r - 2, c);
      Eigen::Vector3d n = tx.cross(ty).normalized();
      if (n.dot(BackProjectPixel(cam, depth, r, c)) > 0) n = -n;
      EXPECT_EQ(one.normal(r, c), n.cast<float>()) << r << "," << c;
      ++checked;
    }
  EXPECT_GT(checked, 300);
  // A distorted camera cannot be unprojected: the same error as before, and none for a map without depth.
  const Camera distorted(CameraModelId::kSimpleRadial, 37, 23, {30, 18.5, 11, 0.1});
  EXPECT_THROW(NormalsFromDepth(depth, distorted), Error);
  EXPECT_NO_THROW(NormalsFromDepth(DepthMap(37, 23), distorted));
}

TEST(MapPixels, FollowColmapsDenseConvention) {
  EXPECT_EQ(MapPixelToImagePoint(3, 7), Eigen::Vector2d(7, 3));
  EXPECT_EQ(ImagePointToMapPixel({7.0, 3.0}), Eigen::Vector2i(7, 3));
  EXPECT_EQ(ImagePointToMapPixel({7.49, 2.51}), Eigen::Vector2i(7, 3));
  EXPECT_EQ(ImagePointToMapPixel({-0.6, 0.2}), Eigen::Vector2i(-1, 0));
  for (int r = 0; r < 5; ++r)
    for (int c = 0; c < 5; ++c) EXPECT_EQ(ImagePointToMapPixel(MapPixelToImagePoint(r, c)), Eigen::Vector2i(c, r));
}

TEST(CameraForMap, ScalesToTheMapSize) {
  const Camera cam = Camera::Pinhole(640, 480, 500, 500, 320, 240);
  EXPECT_EQ(CameraForMap(cam, 640, 480), cam);
  const Camera small = CameraForMap(cam, 160, 120);
  EXPECT_DOUBLE_EQ(small.fx(), 125);
  DepthMap depth(160, 120, 3.0f);
  // Map pixel (60, 80) samples the image point (80, 60) of the map-sized camera: its principal point.
  EXPECT_TRUE(BackProjectPixel(small, depth, 60, 80).isApprox(Eigen::Vector3d(0, 0, 3)));
}

}  // namespace
}  // namespace mvs2
