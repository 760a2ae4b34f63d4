#include "core/pose.h"

#include <cmath>

#include <gtest/gtest.h>

#include "core/error.h"
#include "tests/test_util.h"

namespace mvs2 {
namespace {

Pose RandomPose() {
  Eigen::Vector4d q(test::Uniform(-1, 1), test::Uniform(-1, 1), test::Uniform(-1, 1), test::Uniform(-1, 1));
  return Pose(q, Eigen::Vector3d(test::Uniform(-5, 5), test::Uniform(-5, 5), test::Uniform(-5, 5)));
}

TEST(Pose, HandComputedRotationAboutZ) {
  // 90 degrees about +Z: q = (cos 45, 0, 0, sin 45), stored w first.
  const double s = std::sqrt(0.5);
  const Pose pose(Eigen::Vector4d(s, 0, 0, s), Eigen::Vector3d(1, 2, 3));
  EXPECT_TRUE(pose.apply({1, 0, 0}).isApprox(Eigen::Vector3d(1, 3, 3)));  // R e_x = e_y, plus t
  EXPECT_TRUE(pose.apply({0, 1, 0}).isApprox(Eigen::Vector3d(0, 2, 3)));  // R e_y = -e_x, plus t
  // C = -R^T t; R^T (1, 2, 3) = (2, -1, 3).
  EXPECT_TRUE(pose.center().isApprox(Eigen::Vector3d(-2, 1, -3)));
  EXPECT_NEAR(pose.apply(pose.center()).norm(), 0, 1e-12);
}

TEST(Pose, NormalisesQuaternionAndRejectsBadInput) {
  const Pose pose(Eigen::Vector4d(2, 0, 0, 0), Eigen::Vector3d::Zero());
  EXPECT_DOUBLE_EQ(pose.q[0], 1);
  EXPECT_THROW(Pose(Eigen::Vector4d::Zero(), Eigen::Vector3d::Zero()), Error);
  EXPECT_THROW(Pose(Eigen::Vector4d(1, 0, 0, 0), Eigen::Vector3d(0, NAN, 0)), Error);
  Matrix3x4d bad = Matrix3x4d::Zero();
  bad(0, 0) = bad(1, 1) = 1;
  bad(2, 2) = -1;  // a reflection
  EXPECT_THROW(Pose::FromMatrix(bad), Error);
}

TEST(Pose, MatrixRoundTrip) {
  for (int i = 0; i < 50; ++i) {
    const Pose pose = RandomPose();
    const Pose back = Pose::FromMatrix(pose.matrix());
    // q and -q are the same rotation: compare the matrices and the points they move.
    EXPECT_LT((back.matrix() - pose.matrix()).norm(), 1e-12);
    const Eigen::Vector3d x(1.5, -2, 0.25);
    EXPECT_LT((back.apply(x) - pose.R() * x - pose.t).norm(), 1e-12);
  }
}

TEST(Pose, InverseAndCompose) {
  for (int i = 0; i < 50; ++i) {
    const Pose a = RandomPose(), b = RandomPose();
    const Eigen::Vector3d x(test::Uniform(-3, 3), test::Uniform(-3, 3), test::Uniform(-3, 3));
    EXPECT_LT((a.inverse().apply(a.apply(x)) - x).norm(), 1e-10);
    EXPECT_LT((a.compose(b).apply(x) - a.apply(b.apply(x))).norm(), 1e-10);
    EXPECT_LT((a.compose(a.inverse()).matrix() - Pose().matrix()).norm(), 1e-10);
    // The camera-i-to-camera-j transform maps a point seen by i to the same point seen by j.
    const Pose i_to_j = b.compose(a.inverse());
    EXPECT_LT((i_to_j.apply(a.apply(x)) - b.apply(x)).norm(), 1e-10);
    EXPECT_LT((a.inverse().apply(Eigen::Vector3d::Zero()) - a.center()).norm(), 1e-10);
  }
}

TEST(Pose, LookAtPointsTheCameraAtTheTarget) {
  const Eigen::Vector3d eye(3, -4, 2), target(0.5, 0.2, 0.1), up(0, 0, 1);
  const Pose pose = Pose::LookAt(eye, target, up);
  EXPECT_LT((pose.center() - eye).norm(), 1e-12);
  const Eigen::Vector3d in_cam = pose.apply(target);
  EXPECT_NEAR(in_cam.x(), 0, 1e-12);
  EXPECT_NEAR(in_cam.y(), 0, 1e-12);
  EXPECT_NEAR(in_cam.z(), (target - eye).norm(), 1e-12);
  EXPECT_LT(pose.apply(target + up).y(), 0);  // world up is image up (-Y)
  EXPECT_TRUE(pose.viewing_direction().isApprox((target - eye).normalized()));
  EXPECT_THROW(Pose::LookAt(eye, eye + up, up), Error);
}

}  // namespace
}  // namespace mvs2
