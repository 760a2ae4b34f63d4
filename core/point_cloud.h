// Fused points as every layer sees them: position, normal, colour and the views that saw each point.
//
// PointCloud is the working type (fusion, filters, the fused.ply writer): structure of arrays with the
// visibility lists in one CSR array, so a cloud of millions of points is a handful of allocations instead of
// one per point. FusedPoint is the one-point value type for small clouds, tests and readers.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "core/error.h"

namespace mvs2 {

using Rgb8 = Eigen::Matrix<uint8_t, 3, 1>;

struct FusedPoint {
  Eigen::Vector3f xyz = Eigen::Vector3f::Zero();
  Eigen::Vector3f normal = Eigen::Vector3f::Zero();  // unit, world frame; zero when unknown
  Rgb8 rgb = Rgb8::Zero();
  std::vector<uint32_t> visibility;  // indices of the views (images in sparse-model order) that saw the point
};

class PointCloud {
 public:
  std::vector<Eigen::Vector3f> xyz;
  std::vector<Eigen::Vector3f> normal;  // unit, world frame; zero when unknown
  std::vector<Rgb8> rgb;
  // Point i saw the views visibility[visibility_offsets[i] .. visibility_offsets[i + 1]).
  std::vector<uint32_t> visibility;
  std::vector<size_t> visibility_offsets = {0};

  size_t size() const { return xyz.size(); }
  bool empty() const { return xyz.empty(); }

  void Reserve(size_t points, size_t visibility_entries) {
    xyz.reserve(points);
    normal.reserve(points);
    rgb.reserve(points);
    visibility_offsets.reserve(points + 1);
    visibility.reserve(visibility_entries);
  }

  // Appends a point; its views are `views[0 .. num_views)`.
  void Add(const Eigen::Vector3f& p, const Eigen::Vector3f& n, const Rgb8& c, const uint32_t* views,
           size_t num_views) {
    xyz.push_back(p);
    normal.push_back(n);
    rgb.push_back(c);
    visibility.insert(visibility.end(), views, views + num_views);
    visibility_offsets.push_back(visibility.size());
  }
  // Appends point i of `other`.
  void AddFrom(const PointCloud& other, size_t i) {
    Add(other.xyz[i], other.normal[i], other.rgb[i], other.VisibilityBegin(i), other.NumViews(i));
  }
  void Add(const FusedPoint& p) { Add(p.xyz, p.normal, p.rgb, p.visibility.data(), p.visibility.size()); }

  size_t NumViews(size_t i) const { return visibility_offsets[i + 1] - visibility_offsets[i]; }
  const uint32_t* VisibilityBegin(size_t i) const { return visibility.data() + visibility_offsets[i]; }
  const uint32_t* VisibilityEnd(size_t i) const { return visibility.data() + visibility_offsets[i + 1]; }
  uint32_t* VisibilityBegin(size_t i) { return visibility.data() + visibility_offsets[i]; }
  uint32_t* VisibilityEnd(size_t i) { return visibility.data() + visibility_offsets[i + 1]; }

  FusedPoint Point(size_t i) const {
    FusedPoint p;
    p.xyz = xyz[i];
    p.normal = normal[i];
    p.rgb = rgb[i];
    p.visibility.assign(VisibilityBegin(i), VisibilityEnd(i));
    return p;
  }
  std::vector<FusedPoint> ToPoints() const {
    std::vector<FusedPoint> points(size());
    for (size_t i = 0; i < size(); ++i) points[i] = Point(i);
    return points;
  }
  static PointCloud FromPoints(const std::vector<FusedPoint>& points) {
    PointCloud cloud;
    size_t entries = 0;
    for (const FusedPoint& p : points) entries += p.visibility.size();
    cloud.Reserve(points.size(), entries);
    for (const FusedPoint& p : points) cloud.Add(p);
    return cloud;
  }

  // Throws unless the arrays agree in length and the offsets are a valid CSR index into `visibility`.
  void CheckConsistent() const {
    MVS2_CHECK(normal.size() == xyz.size() && rgb.size() == xyz.size() && visibility_offsets.size() == xyz.size() + 1,
               "point cloud arrays disagree: " << xyz.size() << " positions, " << normal.size() << " normals, "
                                               << rgb.size() << " colours, " << visibility_offsets.size()
                                               << " visibility offsets");
    MVS2_CHECK(visibility_offsets.front() == 0 && visibility_offsets.back() == visibility.size(),
               "point cloud visibility offsets do not span the " << visibility.size() << " visibility entries");
  }
};

}  // namespace mvs2
