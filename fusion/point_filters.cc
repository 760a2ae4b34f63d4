#include "fusion/point_filters.h"

#include <algorithm>
#include <cmath>
#include <map>

#include <pcl/filters/statistical_outlier_removal.h>
#include <pcl/filters/voxel_grid.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>

#include "core/error.h"

namespace mvs2 {
namespace fusion {

void PointFilterOptions::Check() const {
  MVS2_CHECK_GE(sor_neighbors, 0, "outlier removal option sor_neighbors");
  MVS2_CHECK(sor_std_ratio > 0, "outlier removal option sor_std_ratio must be positive, got " << sor_std_ratio);
  MVS2_CHECK(voxel_size >= 0, "voxel_size must not be negative, got " << voxel_size);
}

namespace {

pcl::PointCloud<pcl::PointXYZ>::Ptr ToPcl(const std::vector<FusedPoint>& points) {
  pcl::PointCloud<pcl::PointXYZ>::Ptr cloud(new pcl::PointCloud<pcl::PointXYZ>);
  cloud->resize(points.size());
  for (size_t i = 0; i < points.size(); ++i) {
    (*cloud)[i].x = points[i].xyz.x();
    (*cloud)[i].y = points[i].xyz.y();
    (*cloud)[i].z = points[i].xyz.z();
  }
  return cloud;
}

}  // namespace

std::vector<FusedPoint> CropToBox(const std::vector<FusedPoint>& points, const Eigen::AlignedBox3d& box) {
  std::vector<FusedPoint> out;
  for (const FusedPoint& p : points) {
    if (box.contains(p.xyz.cast<double>())) out.push_back(p);
  }
  return out;
}

std::vector<FusedPoint> RemoveStatisticalOutliers(const std::vector<FusedPoint>& points, int neighbors,
                                                  double std_ratio) {
  if (points.size() <= static_cast<size_t>(neighbors)) return points;
  pcl::StatisticalOutlierRemoval<pcl::PointXYZ> sor;
  sor.setInputCloud(ToPcl(points));
  sor.setMeanK(neighbors);
  sor.setStddevMulThresh(std_ratio);
  pcl::Indices kept;
  sor.filter(kept);
  std::sort(kept.begin(), kept.end());
  std::vector<FusedPoint> out;
  out.reserve(kept.size());
  for (const auto index : kept) out.push_back(points[index]);
  return out;
}

std::vector<FusedPoint> VoxelDownsample(const std::vector<FusedPoint>& points, double voxel_size) {
  if (points.empty()) return points;
  MVS2_CHECK(voxel_size > 0, "voxel size must be positive, got " << voxel_size);
  // PCL's voxel grid indexes voxels with 32-bit integers: refuse a grid it would silently get wrong.
  Eigen::AlignedBox3f box;
  for (const FusedPoint& p : points) box.extend(p.xyz);
  const Eigen::Vector3f extent = box.sizes() / static_cast<float>(voxel_size);
  MVS2_CHECK((static_cast<double>(extent.x()) + 1) * (extent.y() + 1) * (extent.z() + 1) <
                 static_cast<double>(std::numeric_limits<int32_t>::max()),
             "voxel size " << voxel_size << " is too small for a cloud of extent " << box.sizes().transpose());
  pcl::VoxelGrid<pcl::PointXYZ> grid;
  grid.setInputCloud(ToPcl(points));
  const float leaf = static_cast<float>(voxel_size);
  grid.setLeafSize(leaf, leaf, leaf);
  grid.setSaveLeafLayout(true);
  pcl::PointCloud<pcl::PointXYZ> centroids;
  grid.filter(centroids);

  // Average the attributes of the points of each voxel ourselves; PCL only averages positions.
  struct Accumulator {
    Eigen::Vector3d xyz = Eigen::Vector3d::Zero();
    Eigen::Vector3d normal = Eigen::Vector3d::Zero();
    Eigen::Vector3d rgb = Eigen::Vector3d::Zero();
    std::vector<uint32_t> visibility;
    int count = 0;
  };
  std::vector<Accumulator> voxels(centroids.size());
  for (const FusedPoint& p : points) {
    const int index = grid.getCentroidIndex(pcl::PointXYZ(p.xyz.x(), p.xyz.y(), p.xyz.z()));
    MVS2_CHECK(index >= 0 && index < static_cast<int>(voxels.size()), "voxel grid lost a point at "
                                                                          << p.xyz.transpose());
    Accumulator& acc = voxels[index];
    acc.xyz += p.xyz.cast<double>();
    acc.normal += p.normal.cast<double>();
    acc.rgb += p.rgb.cast<double>();
    acc.visibility.insert(acc.visibility.end(), p.visibility.begin(), p.visibility.end());
    ++acc.count;
  }
  std::vector<FusedPoint> out;
  out.reserve(voxels.size());
  for (Accumulator& acc : voxels) {
    if (acc.count == 0) continue;
    FusedPoint p;
    p.xyz = (acc.xyz / acc.count).cast<float>();
    if (acc.normal.norm() > 0) p.normal = acc.normal.normalized().cast<float>();
    for (int ch = 0; ch < 3; ++ch) p.rgb[ch] = static_cast<uint8_t>(std::lround(acc.rgb[ch] / acc.count));
    std::sort(acc.visibility.begin(), acc.visibility.end());
    acc.visibility.erase(std::unique(acc.visibility.begin(), acc.visibility.end()), acc.visibility.end());
    p.visibility = std::move(acc.visibility);
    out.push_back(std::move(p));
  }
  return out;
}

std::vector<FusedPoint> FilterPoints(const std::vector<FusedPoint>& points, const PointFilterOptions& options) {
  options.Check();
  std::vector<FusedPoint> out = points;
  if (!options.bounding_box.isEmpty()) out = CropToBox(out, options.bounding_box);
  if (options.sor_neighbors > 0) out = RemoveStatisticalOutliers(out, options.sor_neighbors, options.sor_std_ratio);
  if (options.voxel_size > 0) out = VoxelDownsample(out, options.voxel_size);
  return out;
}

}  // namespace fusion
}  // namespace mvs2
