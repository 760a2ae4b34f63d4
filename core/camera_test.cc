#include "core/camera.h"

#include <gtest/gtest.h>

#include "core/error.h"
#include "tests/test_util.h"

namespace mvs2 {
namespace {

TEST(CameraModels, IdsNamesAndParameterCountsFollowColmap) {
  const std::vector<std::pair<const char*, size_t>> expected = {
      {"SIMPLE_PINHOLE", 3}, {"PINHOLE", 4},  {"SIMPLE_RADIAL", 4},         {"RADIAL", 5},
      {"OPENCV", 8},         {"OPENCV_FISHEYE", 8}, {"FULL_OPENCV", 12},    {"FOV", 5},
      {"SIMPLE_RADIAL_FISHEYE", 4}, {"RADIAL_FISHEYE", 5}, {"THIN_PRISM_FISHEYE", 12}};
  ASSERT_EQ(CameraModels().size(), expected.size());
  for (size_t id = 0; id < expected.size(); ++id) {
    const CameraModelInfo& info = CameraModelById(static_cast<int>(id));
    EXPECT_STREQ(info.name, expected[id].first);
    EXPECT_EQ(info.param_names.size(), expected[id].second) << info.name;
    EXPECT_EQ(&CameraModelByName(info.name), &info);
  }
}

TEST(CameraModels, UnknownIdAndNameAreErrorsNamingThem) {
  try {
    CameraModelById(11);
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("unknown camera model id 11"), std::string::npos) << e.what();
  }
  EXPECT_THROW(CameraModelById(-1), Error);
  EXPECT_THROW(CameraModelByName("SIMPLE_DIVISION"), Error);
}

TEST(Camera, RejectsWrongParameterCountsAndBadValues) {
  EXPECT_THROW(Camera(CameraModelId::kPinhole, 640, 480, {500, 500, 320}), Error);
  EXPECT_THROW(Camera(CameraModelId::kPinhole, 0, 480, {500, 500, 320, 240}), Error);
  EXPECT_THROW(Camera(CameraModelId::kPinhole, 640, 480, {500, std::nan(""), 320, 240}), Error);
  EXPECT_THROW(Camera(CameraModelId::kSimplePinhole, 640, 480, {-5, 320, 240}), Error);
  EXPECT_NO_THROW(Camera(CameraModelId::kOpenCV, 640, 480, {500, 500, 320, 240, 0.1, -0.01, 0, 0}));
}

TEST(Camera, AccessorsForEveryModelFamily) {
  const Camera simple(CameraModelId::kSimpleRadial, 100, 80, {90, 50, 40, 0.01});
  EXPECT_EQ(simple.fx(), 90);
  EXPECT_EQ(simple.fy(), 90);
  EXPECT_EQ(simple.cx(), 50);
  EXPECT_EQ(simple.cy(), 40);
  const Camera full(CameraModelId::kFullOpenCV, 100, 80, {90, 91, 51, 41, 0, 0, 0, 0, 0, 0, 0, 0});
  EXPECT_EQ(full.fy(), 91);
  EXPECT_EQ(full.cy(), 41);
  EXPECT_FALSE(full.IsPinholeFamily());
  EXPECT_THROW(full.project({0, 0, 1}), Error);
}

TEST(Camera, ProjectsByHand) {
  const Camera cam = Camera::Pinhole(640, 480, 500, 400, 320, 240);
  const Eigen::Vector2d px = cam.project({0.2, -0.1, 2.0});
  EXPECT_DOUBLE_EQ(px.x(), 500 * 0.1 + 320);
  EXPECT_DOUBLE_EQ(px.y(), 400 * -0.05 + 240);
  // The principal ray hits the exact image centre under the corner convention.
  EXPECT_TRUE(cam.project({0, 0, 1}).isApprox(Eigen::Vector2d(320, 240)));
}

TEST(Camera, ProjectionRoundTrips) {
  const Camera cam = Camera::Pinhole(640, 480, 512.3, 498.7, 321.1, 238.4);
  for (int i = 0; i < 200; ++i) {
    const Eigen::Vector2d px(test::Uniform(0, 640), test::Uniform(0, 480));
    const double depth = test::Uniform(0.1, 50);
    const Eigen::Vector3d X = cam.unproject(px, depth);
    EXPECT_NEAR(X.z(), depth, 1e-12);
    EXPECT_LT((cam.project(X) - px).norm(), 1e-9);
  }
  const Camera simple(CameraModelId::kSimplePinhole, 64, 48, {60, 32, 24});
  const Eigen::Vector3d X(0.3, 0.2, 1.7);
  EXPECT_LT((simple.unproject(simple.project(X), 1.7) - X).norm(), 1e-12);
}

TEST(Camera, ScalingFollowsTheCornerConvention) {
  const Camera cam = Camera::Pinhole(640, 480, 500, 500, 320, 240);
  const Camera half = cam.scaled(320, 240);
  EXPECT_EQ(half.width(), 320);
  EXPECT_DOUBLE_EQ(half.fx(), 250);
  EXPECT_DOUBLE_EQ(half.cx(), 160);  // the centre stays the centre: no half-pixel shift
  EXPECT_DOUBLE_EQ(half.cy(), 120);
  // A 3D point lands on the same relative image position at both sizes: x_half = x_full * 0.5.
  for (int i = 0; i < 50; ++i) {
    const Eigen::Vector3d X(test::Uniform(-1, 1), test::Uniform(-1, 1), test::Uniform(1, 5));
    EXPECT_LT((half.project(X) - 0.5 * cam.project(X)).norm(), 1e-9);
  }
  // The centre of pixel (0, 0) of the half image, (0.5, 0.5), covers full-size pixels 0 and 1: its centre
  // in full-size coordinates is (1, 1), the corner between them, not the centre (0.5, 0.5) of pixel 0.
  const Eigen::Vector3d ray = half.ray({0.5, 0.5});
  EXPECT_LT((cam.project(ray) - Eigen::Vector2d(1, 1)).norm(), 1e-12);
}

TEST(Camera, ScalingAnisotropicAndToMaxSize) {
  const Camera cam(CameraModelId::kSimpleRadial, 2832, 2128, {2400, 1416, 1064, 0.02});
  const Camera small = cam.scaled_to_max_size(1600);
  EXPECT_EQ(small.width(), 1600);
  EXPECT_EQ(small.height(), 1202);  // round(2128 * 1600 / 2832) = round(1202.26)
  const double sx = 1600.0 / 2832, sy = 1202.0 / 2128;
  EXPECT_NEAR(small.fx(), 2400 * 0.5 * (sx + sy), 1e-9);
  EXPECT_NEAR(small.cx(), 1416 * sx, 1e-9);
  EXPECT_NEAR(small.cy(), 1064 * sy, 1e-9);
  EXPECT_EQ(small.params()[3], 0.02);  // distortion is unit-free
  EXPECT_EQ(cam.scaled_to_max_size(4000), cam);
  const Camera pin = Camera::Pinhole(100, 50, 80, 80, 50, 25).scaled(200, 75);
  EXPECT_DOUBLE_EQ(pin.fx(), 160);
  EXPECT_DOUBLE_EQ(pin.fy(), 120);
  EXPECT_DOUBLE_EQ(pin.cy(), 37.5);
}

TEST(Camera, FromKAndInImage) {
  Eigen::Matrix3d K;
  K << 500, 0, 320, 0, 510, 240, 0, 0, 1;
  const Camera cam = Camera::FromK(640, 480, K);
  EXPECT_TRUE(cam.K().isApprox(K));
  K(0, 1) = 3;
  EXPECT_THROW(Camera::FromK(640, 480, K), Error);
  EXPECT_TRUE(cam.InImage({0, 0}));
  EXPECT_TRUE(cam.InImage({639.99, 479.99}));
  EXPECT_FALSE(cam.InImage({640, 10}));
  EXPECT_FALSE(cam.InImage({-0.01, 10}));
}

}  // namespace
}  // namespace mvs2
