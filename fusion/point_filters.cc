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

pcl::PointCloud<pcl::PointXYZ>::Ptr ToPcl(const PointCloud& points) {
  pcl::PointCloud<pcl::PointXYZ>::Ptr cloud(new pcl::PointCloud<pcl::PointXYZ>);
  cloud->resize(points.size());
  for (size_t i = 0; i < points.size(); ++i) {
    (*cloud)[i].x = points.xyz[i].x();
    (*cloud)[i].y = points.xyz[i].y();
    (*cloud)[i].z = points.xyz[i].z();
  }
  return cloud;
}

template <typename Indices>
PointCloud Subset(const PointCloud& points, const Indices& kept) {
  PointCloud out;
  size_t entries = 0;
  for (const auto index : kept) entries += points.NumViews(index);
  out.Reserve(kept.size(), entries);
  for (const auto index : kept) out.AddFrom(points, index);
  return out;
}

}  // namespace

PointCloud CropToBox(const PointCloud& points, const Eigen::AlignedBox3d& box) {
  std::vector<size_t> kept;
  for (size_t i = 0; i < points.size(); ++i) {
    if (box.contains(points.xyz[i].cast<double>())) kept.push_back(i);
  }
  return Subset(points, kept);
}

PointCloud RemoveStatisticalOutliers(const PointCloud& points, int neighbors, double std_ratio) {
  if (points.size() <= static_cast<size_t>(neighbors)) return points;
  pcl::StatisticalOutlierRemoval<pcl::PointXYZ> sor;
  sor.setInputCloud(ToPcl(points));
  sor.setMeanK(neighbors);
  sor.setStddevMulThresh(std_ratio);
  pcl::Indices kept;
  sor.filter(kept);
  std::sort(kept.begin(), kept.end());
  return Subset(points, kept);
}

PointCloud VoxelDownsample(const PointCloud& points, double voxel_size) {
  if (points.empty()) return points;
  MVS2_CHECK(voxel_size > 0, "voxel size must be positive, got " << voxel_size);
  // PCL's voxel grid indexes voxels with 32-bit integers: refuse a grid it would silently get wrong.
  Eigen::AlignedBox3f box;
  for (const Eigen::Vector3f& p : points.xyz) box.extend(p);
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
  for (size_t i = 0; i < points.size(); ++i) {
    const Eigen::Vector3f& p = points.xyz[i];
    const int index = grid.getCentroidIndex(pcl::PointXYZ(p.x(), p.y(), p.z()));
    MVS2_CHECK(index >= 0 && index < static_cast<int>(voxels.size()), "voxel grid lost a point at "
                                                                          << p.transpose());
    Accumulator& acc = voxels[index];
    acc.xyz += p.cast<double>();
    acc.normal += points.normal[i].cast<double>();
    acc.rgb += points.rgb[i].cast<double>();
    acc.visibility.insert(acc.visibility.end(), points.VisibilityBegin(i), points.VisibilityEnd(i));
    ++acc.count;
  }
  PointCloud out;
  out.Reserve(voxels.size(), points.visibility.size());
  for (Accumulator& acc : voxels) {
    if (acc.count == 0) continue;
    const Eigen::Vector3f xyz = (acc.xyz / acc.count).cast<float>();
    const Eigen::Vector3f normal =
        acc.normal.norm() > 0 ? Eigen::Vector3f(acc.normal.normalized().cast<float>()) : Eigen::Vector3f::Zero();
    Rgb8 rgb;
    for (int ch = 0; ch < 3; ++ch) rgb[ch] = static_cast<uint8_t>(std::lround(acc.rgb[ch] / acc.count));
    std::sort(acc.visibility.begin(), acc.visibility.end());
    acc.visibility.erase(std::unique(acc.visibility.begin(), acc.visibility.end()), acc.visibility.end());
    out.Add(xyz, normal, rgb, acc.visibility.data(), acc.visibility.size());
  }
  return out;
}

PointCloud FilterPoints(const PointCloud& points, const PointFilterOptions& options) {
  options.Check();
  PointCloud out = points;
  if (!options.bounding_box.isEmpty()) out = CropToBox(out, options.bounding_box);
  if (options.sor_neighbors > 0) out = RemoveStatisticalOutliers(out, options.sor_neighbors, options.sor_std_ratio);
  if (options.voxel_size > 0) out = VoxelDownsample(out, options.voxel_size);
  return out;
}

}  // namespace fusion
}  // namespace mvs2
