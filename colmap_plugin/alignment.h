// Similarity alignment of point sets (e.g. SfM camera centres to reference cameras): Umeyama's closed form as
// the starting value, refined by Ceres with a robust loss so that a few wrong correspondences do not pull it.
#pragma once

#include <vector>

#include <Eigen/Core>

namespace mvs2 {
namespace colmap {

// x -> scale * R * x + t.
struct Similarity3 {
  double scale = 1.0;
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
  Eigen::Vector3d Apply(const Eigen::Vector3d& x) const { return scale * (R * x) + t; }
};

struct AlignmentOptions {
  // Scale of the Cauchy loss in target units; residuals well above it count little. <= 0: 1% of the target
  // points' extent (their RMS distance from their centroid).
  double loss_scale = 0.0;
  int max_num_iterations = 100;

  // Throws naming the bad field and its value.
  void Check() const;
};

struct AlignmentResult {
  Similarity3 transform;
  std::vector<double> residuals;  // |Apply(source_i) - target_i|
  double rms_error = 0.0;
  double max_error = 0.0;
};

// Needs at least 3 non-collinear pairs; throws otherwise or when the sizes differ.
AlignmentResult AlignSimilarity(const std::vector<Eigen::Vector3d>& source, const std::vector<Eigen::Vector3d>& target,
                                const AlignmentOptions& options = {});

}  // namespace colmap
}  // namespace mvs2
