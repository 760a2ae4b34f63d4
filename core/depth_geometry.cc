#include "core/depth_geometry.h"

#include <cmath>

#include "core/thread_pool.h"

namespace mvs2 {

Camera CameraForMap(const Camera& camera, int map_width, int map_height) {
  if (camera.width() == map_width && camera.height() == map_height) return camera;
  return camera.scaled(map_width, map_height);
}

Eigen::Vector3d BackProjectPixel(const Camera& camera, const DepthMap& depth, int row, int col) {
  return camera.unproject(MapPixelToImagePoint(row, col), depth.at(row, col));
}

namespace {

// The usable neighbour of (row, col) in direction (dr, dc): valid and without a depth jump.
bool UsableNeighbour(const DepthMap& depth, int row, int col, int dr, int dc, double max_jump) {
  const int r = row + dr, c = col + dc;
  if (!depth.InBounds(r, c) || !depth.IsValid(r, c)) return false;
  const double d0 = depth.at(row, col), d1 = depth.at(r, c);
  return std::abs(d1 - d0) <= max_jump * d0;
}

}  // namespace

NormalMap NormalsFromDepth(const DepthMap& depth, const Camera& camera_in, double max_relative_jump, int stride,
                           int num_threads) {
  MVS2_CHECK(stride >= 1, "normals from depth: the stride must be at least 1 pixel, got " << stride);
  const Camera camera = CameraForMap(camera_in, depth.width(), depth.height());
  if (!camera.IsPinholeFamily()) {
    // Camera::unproject's error, as before: only a map with depth needs the unprojection.
    for (int row = 0; row < depth.height(); ++row)
      for (int col = 0; col < depth.width(); ++col)
        if (depth.IsValid(row, col)) BackProjectPixel(camera, depth, row, col);
    return NormalMap(depth.width(), depth.height());
  }
  // Camera::unproject's arithmetic, with the camera's parameters read once instead of per pixel.
  const double fx = camera.fx(), fy = camera.fy(), cx = camera.cx(), cy = camera.cy();
  auto back_project = [&](int row, int col) -> Eigen::Vector3d {
    const Eigen::Vector2d p = MapPixelToImagePoint(row, col);
    return Eigen::Vector3d((p.x() - cx) / fx, (p.y() - cy) / fy, 1.0) * static_cast<double>(depth.at(row, col));
  };
  NormalMap normals(depth.width(), depth.height());
  // Rows are independent: every pixel reads the depth only and writes its own normal.
  ParallelFor(depth.height(), num_threads, [&](size_t row_index, int) {
    const int row = static_cast<int>(row_index);
    for (int col = 0; col < depth.width(); ++col) {
      if (!depth.IsValid(row, col)) continue;
      const Eigen::Vector3d center = back_project(row, col);
      auto tangent = [&](int dr, int dc, Eigen::Vector3d* out) {
        const bool fwd = UsableNeighbour(depth, row, col, dr, dc, max_relative_jump);
        const bool bwd = UsableNeighbour(depth, row, col, -dr, -dc, max_relative_jump);
        if (!fwd && !bwd) return false;
        const Eigen::Vector3d a = fwd ? back_project(row + dr, col + dc) : center;
        const Eigen::Vector3d b = bwd ? back_project(row - dr, col - dc) : center;
        *out = a - b;
        return true;
      };
      Eigen::Vector3d tx, ty;
      if (!tangent(0, stride, &tx) || !tangent(stride, 0, &ty)) continue;
      Eigen::Vector3d n = tx.cross(ty);
      const double norm = n.norm();
      if (!(norm > 0)) continue;
      n /= norm;
      if (n.dot(center) > 0) n = -n;  // face the camera (the camera centre is the origin)
      normals.set_normal(row, col, n.cast<float>());
    }
  });
  return normals;
}

}  // namespace mvs2
