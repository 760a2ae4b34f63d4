// Optional clean-up of a fused cloud with PCL. Each filter keeps the points' normals, colours and visibility
// (merged where points are merged), so the result is still a valid fused.ply + fused.ply.vis.
#pragma once

#include <vector>

#include <Eigen/Geometry>

#include "core/point_cloud.h"

namespace mvs2 {
namespace fusion {

struct PointFilterOptions {
  // Statistical outlier removal: a point is dropped when its mean distance to its `sor_neighbors` nearest
  // neighbours exceeds the cloud's mean of that distance by `sor_std_ratio` standard deviations.
  // 0 neighbours disables the filter.
  int sor_neighbors = 0;
  double sor_std_ratio = 2.0;
  // Voxel-grid down-sampling: points in one voxel of this edge length become their centroid (normals and
  // colours averaged, visibility merged). 0 disables it.
  double voxel_size = 0.0;
  // Points outside the box are dropped; an empty box (the default) keeps everything.
  Eigen::AlignedBox3d bounding_box;

  void Check() const;
  bool Enabled() const { return sor_neighbors > 0 || voxel_size > 0 || !bounding_box.isEmpty(); }
};

// Crop, then outlier removal, then down-sampling, each only when enabled.
PointCloud FilterPoints(const PointCloud& points, const PointFilterOptions& options);

PointCloud CropToBox(const PointCloud& points, const Eigen::AlignedBox3d& box);
PointCloud RemoveStatisticalOutliers(const PointCloud& points, int neighbors, double std_ratio);
PointCloud VoxelDownsample(const PointCloud& points, double voxel_size);

}  // namespace fusion
}  // namespace mvs2
