// A fused point as every layer sees it: position, normal, colour and the views that saw it.
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

namespace mvs2 {

struct FusedPoint {
  Eigen::Vector3f xyz = Eigen::Vector3f::Zero();
  Eigen::Vector3f normal = Eigen::Vector3f::Zero();  // unit, world frame; zero when unknown
  Eigen::Matrix<uint8_t, 3, 1> rgb = Eigen::Matrix<uint8_t, 3, 1>::Zero();
  std::vector<uint32_t> visibility;  // indices of the views (images in sparse-model order) that saw the point
};

}  // namespace mvs2
