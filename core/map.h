// Float images with invalid = 0: depth maps (1 channel) and normal maps (3 channels).
//
// Storage is planar, value(row, col, ch) at ch * W * H + row * W + col, which is exactly COLMAP's .bin
// layout, so reading and writing is a straight copy.
#pragma once

#include <cstddef>
#include <vector>

#include <Eigen/Core>

#include "core/error.h"

namespace mvs2 {

template <int C>
class FloatMap {
 public:
  static constexpr int kChannels = C;

  FloatMap() = default;
  FloatMap(int width, int height, float fill = 0.0f) { Resize(width, height, fill); }

  void Resize(int width, int height, float fill = 0.0f) {
    MVS2_CHECK(width >= 0 && height >= 0, "map size must not be negative, got " << width << "x" << height);
    width_ = width;
    height_ = height;
    data_.assign(static_cast<size_t>(width) * height * C, fill);
  }

  int width() const { return width_; }
  int height() const { return height_; }
  int channels() const { return C; }
  bool empty() const { return data_.empty(); }
  size_t NumPixels() const { return static_cast<size_t>(width_) * height_; }

  float& at(int row, int col, int ch = 0) { return data_[Index(row, col, ch)]; }
  float at(int row, int col, int ch = 0) const { return data_[Index(row, col, ch)]; }
  bool InBounds(int row, int col) const { return row >= 0 && col >= 0 && row < height_ && col < width_; }

  // A pixel is valid when its first channel is positive (depth) or, for vectors, when it is non-zero.
  bool IsValid(int row, int col) const {
    if (C == 1) return at(row, col) > 0.0f;
    for (int ch = 0; ch < C; ++ch) {
      if (at(row, col, ch) != 0.0f) return true;
    }
    return false;
  }
  size_t CountValid() const {
    size_t count = 0;
    for (int r = 0; r < height_; ++r)
      for (int c = 0; c < width_; ++c) count += IsValid(r, c) ? 1 : 0;
    return count;
  }

  std::vector<float>& data() { return data_; }
  const std::vector<float>& data() const { return data_; }

 private:
  size_t Index(int row, int col, int ch) const {
    return static_cast<size_t>(ch) * width_ * height_ + static_cast<size_t>(row) * width_ + col;
  }

  int width_ = 0;
  int height_ = 0;
  std::vector<float> data_;
};

// z-depth along the camera's +Z axis; <= 0 means no depth.
using DepthMap = FloatMap<1>;

// Unit normals in the camera frame, pointing towards the camera; (0, 0, 0) means no normal.
class NormalMap : public FloatMap<3> {
 public:
  using FloatMap<3>::FloatMap;
  Eigen::Vector3f normal(int row, int col) const { return {at(row, col, 0), at(row, col, 1), at(row, col, 2)}; }
  void set_normal(int row, int col, const Eigen::Vector3f& n) {
    at(row, col, 0) = n.x();
    at(row, col, 1) = n.y();
    at(row, col, 2) = n.z();
  }
};

}  // namespace mvs2
