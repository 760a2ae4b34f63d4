#include "colmap_plugin/alignment.h"

#include <cmath>

#include <Eigen/Geometry>
#include <ceres/ceres.h>
#include <ceres/rotation.h>

#include "core/error.h"

namespace mvs2 {
namespace colmap {

namespace {

// Residual target - (exp(log_scale) * R(angle_axis) * source + t).
struct SimilarityResidual {
  SimilarityResidual(const Eigen::Vector3d& source, const Eigen::Vector3d& target) : source_(source), target_(target) {}

  template <typename T>
  bool operator()(const T* angle_axis, const T* translation, const T* log_scale, T* residual) const {
    const T x[3] = {T(source_.x()), T(source_.y()), T(source_.z())};
    T rotated[3];
    ceres::AngleAxisRotatePoint(angle_axis, x, rotated);
    const T scale = exp(log_scale[0]);
    for (int k = 0; k < 3; ++k) residual[k] = scale * rotated[k] + translation[k] - T(target_[k]);
    return true;
  }

  Eigen::Vector3d source_;
  Eigen::Vector3d target_;
};

}  // namespace

void AlignmentOptions::Check() const {
  MVS2_CHECK(std::isfinite(loss_scale), "AlignmentOptions: loss_scale must be finite, got " << loss_scale);
  MVS2_CHECK(max_num_iterations >= 1, "AlignmentOptions: max_num_iterations must be positive, got "
                                          << max_num_iterations);
}

AlignmentResult AlignSimilarity(const std::vector<Eigen::Vector3d>& source, const std::vector<Eigen::Vector3d>& target,
                                const AlignmentOptions& options) {
  options.Check();
  MVS2_CHECK_EQ(source.size(), target.size(), "similarity alignment needs as many source as target points");
  MVS2_CHECK_GE(source.size(), 3u, "similarity alignment needs at least 3 point pairs");
  const int n = static_cast<int>(source.size());
  Eigen::Matrix3Xd src(3, n), dst(3, n);
  for (int i = 0; i < n; ++i) {
    MVS2_CHECK(source[i].allFinite() && target[i].allFinite(), "similarity alignment: pair " << i << " is not finite");
    src.col(i) = source[i];
    dst.col(i) = target[i];
  }
  const Eigen::Vector3d src_mean = src.rowwise().mean();
  const Eigen::Vector3d dst_mean = dst.rowwise().mean();
  const Eigen::Matrix3Xd src_centered = src.colwise() - src_mean;
  const Eigen::Matrix3Xd dst_centered = dst.colwise() - dst_mean;
  const Eigen::JacobiSVD<Eigen::Matrix3Xd> svd(src_centered);
  MVS2_CHECK(svd.singularValues()[1] > 1e-9 * std::max(1.0, svd.singularValues()[0]),
             "similarity alignment: the source points are collinear or coincide");
  const double target_extent = std::sqrt(dst_centered.squaredNorm() / n);
  MVS2_CHECK(target_extent > 0, "similarity alignment: the target points coincide");

  // Closed form (least squares, not robust) as the starting value.
  const Eigen::Matrix4d umeyama = Eigen::umeyama(src, dst, true);
  const double scale0 = umeyama.topLeftCorner<3, 3>().col(0).norm();
  const Eigen::Matrix3d R0 = umeyama.topLeftCorner<3, 3>() / scale0;
  const Eigen::AngleAxisd aa0(R0);
  const Eigen::Vector3d aa_init = aa0.angle() * aa0.axis();
  const Eigen::Vector3d t_init = umeyama.topRightCorner<3, 1>();
  double angle_axis[3] = {aa_init.x(), aa_init.y(), aa_init.z()};
  double translation[3] = {t_init.x(), t_init.y(), t_init.z()};
  double log_scale = std::log(scale0);

  const double loss_scale = options.loss_scale > 0 ? options.loss_scale : 0.01 * target_extent;
  ceres::Problem problem;
  for (int i = 0; i < n; ++i) {
    problem.AddResidualBlock(new ceres::AutoDiffCostFunction<SimilarityResidual, 3, 3, 3, 1>(
                                 new SimilarityResidual(source[i], target[i])),
                             new ceres::CauchyLoss(loss_scale), angle_axis, translation, &log_scale);
  }
  ceres::Solver::Options solver_options;
  solver_options.max_num_iterations = options.max_num_iterations;
  solver_options.linear_solver_type = ceres::DENSE_QR;
  solver_options.function_tolerance = 1e-12;
  solver_options.parameter_tolerance = 1e-12;
  solver_options.logging_type = ceres::SILENT;
  ceres::Solver::Summary summary;
  ceres::Solve(solver_options, &problem, &summary);
  MVS2_CHECK(summary.IsSolutionUsable(), "similarity alignment: Ceres failed: " << summary.BriefReport());

  AlignmentResult result;
  const Eigen::Vector3d aa = Eigen::Map<const Eigen::Vector3d>(angle_axis);
  result.transform.scale = std::exp(log_scale);
  result.transform.R = aa.norm() > 0 ? Eigen::AngleAxisd(aa.norm(), aa.normalized()).toRotationMatrix()
                                     : Eigen::Matrix3d::Identity();
  result.transform.t = Eigen::Map<const Eigen::Vector3d>(translation);
  double sum_sq = 0.0;
  for (int i = 0; i < n; ++i) {
    const double e = (result.transform.Apply(source[i]) - target[i]).norm();
    result.residuals.push_back(e);
    sum_sq += e * e;
    result.max_error = std::max(result.max_error, e);
  }
  result.rms_error = std::sqrt(sum_sq / n);
  return result;
}

}  // namespace colmap
}  // namespace mvs2
