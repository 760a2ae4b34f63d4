#include "network/geometric_filter.h"

#include <algorithm>
#include <cmath>

#include <Eigen/Core>

#include "core/error.h"
#include "core/thread_pool.h"

namespace mvs2 {
namespace network {

Mask ConsistentWithNeighbour(const DepthMap& ref, const Camera& ref_camera, const Pose& ref_pose, const DepthMap& src,
                             const Camera& src_camera, const Pose& src_pose, const ConsistencyOptions& options,
                             int num_threads) {
  options.Check();
  MVS2_CHECK(!options.bilinear, "geometric filter: the bilinear mode is the training's (network/consistency.h)");
  MVS2_CHECK(ref.width() == ref_camera.width() && ref.height() == ref_camera.height() &&
                 src.width() == src_camera.width() && src.height() == src_camera.height(),
             "geometric filter: each depth map must be its camera's size");
  const int width = ref.width(), height = ref.height();
  const int src_width = src.width(), src_height = src.height();
  Mask out(width, height, 0);
  // Reference camera frame to the neighbour's: x_s = R x_r + t.
  const Eigen::Matrix3d R = src_pose.R() * ref_pose.R().transpose();
  const Eigen::Vector3d t = src_pose.t - R * ref_pose.t;
  const Eigen::Matrix3d R_back = R.transpose();
  const Eigen::Vector3d src_centre = -R_back * t;  // the neighbour's centre in the reference's frame
  const double fx = ref_camera.fx(), fy = ref_camera.fy(), cx = ref_camera.cx(), cy = ref_camera.cy();
  const double sfx = src_camera.fx(), sfy = src_camera.fy(), scx = src_camera.cx(), scy = src_camera.cy();
  const bool check_pixels = options.pixel_tau > 0.0;
  const bool check_angle = options.min_triangulation_angle_deg > 0.0;
  const double max_cos = std::cos(options.min_triangulation_angle_deg * M_PI / 180.0);
  constexpr double kMinDepth = 1e-6;
  ParallelFor(height, num_threads, [&](size_t row_index, int) {
    const int row = static_cast<int>(row_index);
    for (int col = 0; col < width; ++col) {
      const double d = ref.at(row, col);
      if (!(d > 0.0)) continue;
      const Eigen::Vector3d X((col - cx) / fx * d, (row - cy) / fy * d, d);
      const Eigen::Vector3d Y = R * X + t;
      if (!(Y.z() > kMinDepth)) continue;
      const double u = sfx * Y.x() / Y.z() + scx, v = sfy * Y.y() / Y.z() + scy;
      // Inside the neighbour's image: its pixels' cells [-0.5, size - 0.5) around their sample points.
      if (!(u >= -0.5 && u < src_width - 0.5 && v >= -0.5 && v < src_height - 0.5)) continue;
      const int su = std::min(src_width - 1, std::max(0, static_cast<int>(std::nearbyint(u))));
      const int sv = std::min(src_height - 1, std::max(0, static_cast<int>(std::nearbyint(v))));
      const double ds = src.at(sv, su);
      if (!(ds > 0.0)) continue;
      const Eigen::Vector3d Xs((u - scx) / sfx * ds, (v - scy) / sfy * ds, ds);
      const Eigen::Vector3d back = R_back * (Xs - t);
      if (!(back.z() > kMinDepth)) continue;
      if (std::abs(d - back.z()) > options.depth_tau * d) continue;
      if (check_pixels) {
        const double bu = fx * back.x() / back.z() + cx - col, bv = fy * back.y() / back.z() + cy - row;
        if (bu * bu + bv * bv > options.pixel_tau * options.pixel_tau) continue;
      }
      if (check_angle) {
        const Eigen::Vector3d from_src = X - src_centre;
        if (X.dot(from_src) > max_cos * X.norm() * from_src.norm()) continue;
      }
      out.at(row, col) = 1;
    }
  });
  return out;
}

}  // namespace network
}  // namespace mvs2
