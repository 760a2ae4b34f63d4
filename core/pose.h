// Rigid world-to-camera transform, COLMAP's convention: x_cam = R * x_world + t, quaternion stored w first.
#pragma once

#include <string>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace mvs2 {

using Matrix3x4d = Eigen::Matrix<double, 3, 4>;

struct Pose {
  // Unit Hamilton quaternion (qw, qx, qy, qz), as in images.bin/images.txt.
  Eigen::Vector4d q = Eigen::Vector4d(1, 0, 0, 0);
  Eigen::Vector3d t = Eigen::Vector3d::Zero();

  Pose() = default;
  // The quaternion is normalised; a zero or non-finite quaternion throws.
  Pose(const Eigen::Vector4d& qvec, const Eigen::Vector3d& tvec);
  // R must be a rotation (orthonormal, det +1) to 1e-6, else throws.
  static Pose FromRotation(const Eigen::Matrix3d& R, const Eigen::Vector3d& tvec);
  // [R | t]; R must be a rotation (orthonormal, det +1) to 1e-6, else throws.
  static Pose FromMatrix(const Matrix3x4d& Rt);
  // The pose of a camera at `center` with world-to-camera rotation R.
  static Pose FromCenter(const Eigen::Matrix3d& R, const Eigen::Vector3d& center);
  // A camera at `eye` looking at `target`, with image up roughly along `up` (image +Y points away from up).
  static Pose LookAt(const Eigen::Vector3d& eye, const Eigen::Vector3d& target, const Eigen::Vector3d& up);

  Eigen::Matrix3d R() const;
  Matrix3x4d matrix() const;
  Eigen::Quaterniond quaternion() const { return Eigen::Quaterniond(q[0], q[1], q[2], q[3]); }

  // Camera centre in world coordinates: -R^T t.
  Eigen::Vector3d center() const;
  // Viewing direction (+Z of the camera) in world coordinates.
  Eigen::Vector3d viewing_direction() const;
  // x_cam = R x + t.
  Eigen::Vector3d apply(const Eigen::Vector3d& x) const;
  // Camera-to-world transform.
  Pose inverse() const;
  // (this * other)(x) = this(other(x)): apply `other` first. For world-to-camera poses,
  // cam_j.compose(cam_i.inverse()) maps camera i's frame into camera j's.
  Pose compose(const Pose& other) const;

  std::string ToString() const;
};

}  // namespace mvs2
