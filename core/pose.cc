#include "core/pose.h"

#include <cmath>
#include <sstream>

#include "core/error.h"

namespace mvs2 {

Pose::Pose(const Eigen::Vector4d& qvec, const Eigen::Vector3d& tvec) : q(qvec), t(tvec) {
  const double norm = q.norm();
  MVS2_CHECK(std::isfinite(norm) && norm > 1e-12, "pose quaternion [" << qvec.transpose() << "] is not a rotation");
  MVS2_CHECK(t.allFinite(), "pose translation [" << tvec.transpose() << "] is not finite");
  q /= norm;
}

Pose Pose::FromRotation(const Eigen::Matrix3d& R, const Eigen::Vector3d& tvec) {
  MVS2_CHECK(R.allFinite() && (R * R.transpose() - Eigen::Matrix3d::Identity()).norm() < 1e-6 &&
                 R.determinant() > 0,
             "matrix is not a rotation: [" << R.row(0) << "; " << R.row(1) << "; " << R.row(2) << "]");
  const Eigen::Quaterniond quat(R);
  return Pose(Eigen::Vector4d(quat.w(), quat.x(), quat.y(), quat.z()), tvec);
}

Pose Pose::FromMatrix(const Matrix3x4d& Rt) {
  return FromRotation(Rt.leftCols<3>(), Rt.col(3));
}

Pose Pose::FromCenter(const Eigen::Matrix3d& R, const Eigen::Vector3d& center) {
  return FromRotation(R, -R * center);
}

Pose Pose::LookAt(const Eigen::Vector3d& eye, const Eigen::Vector3d& target, const Eigen::Vector3d& up) {
  const Eigen::Vector3d z = (target - eye).normalized();
  Eigen::Vector3d x = z.cross(up);
  MVS2_CHECK(x.norm() > 1e-9, "look-at: viewing direction [" << z.transpose() << "] is parallel to up");
  x.normalize();
  const Eigen::Vector3d y = z.cross(x);  // image +Y (down) points away from `up`
  Eigen::Matrix3d R;
  R.row(0) = x.transpose();
  R.row(1) = y.transpose();
  R.row(2) = z.transpose();
  return FromCenter(R, eye);
}

Eigen::Matrix3d Pose::R() const { return quaternion().toRotationMatrix(); }

Matrix3x4d Pose::matrix() const {
  Matrix3x4d Rt;
  Rt.leftCols<3>() = R();
  Rt.col(3) = t;
  return Rt;
}

Eigen::Vector3d Pose::center() const { return -(R().transpose() * t); }

Eigen::Vector3d Pose::viewing_direction() const { return R().row(2).transpose(); }

Eigen::Vector3d Pose::apply(const Eigen::Vector3d& x) const { return quaternion() * x + t; }

Pose Pose::inverse() const {
  const Eigen::Quaterniond inv = quaternion().conjugate();
  return Pose(Eigen::Vector4d(inv.w(), inv.x(), inv.y(), inv.z()), -(inv * t));
}

Pose Pose::compose(const Pose& other) const {
  const Eigen::Quaterniond qc = quaternion() * other.quaternion();
  return Pose(Eigen::Vector4d(qc.w(), qc.x(), qc.y(), qc.z()), quaternion() * other.t + t);
}

std::string Pose::ToString() const {
  std::ostringstream out;
  out << "q=[" << q.transpose() << "] t=[" << t.transpose() << "]";
  return out.str();
}

}  // namespace mvs2
