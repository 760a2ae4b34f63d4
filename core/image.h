// Small 8-bit images shared by layers that must not see OpenCV: colours for fusion, masks.
#pragma once

#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "core/error.h"

namespace mvs2 {

// Interleaved 8-bit image with C channels (RGB order for colour images).
template <int C>
class Image8 {
 public:
  Image8() = default;
  Image8(int width, int height, uint8_t fill = 0) { Resize(width, height, fill); }
  void Resize(int width, int height, uint8_t fill = 0) {
    MVS2_CHECK(width >= 0 && height >= 0, "image size must not be negative, got " << width << "x" << height);
    width_ = width;
    height_ = height;
    data_.assign(static_cast<size_t>(width) * height * C, fill);
  }
  int width() const { return width_; }
  int height() const { return height_; }
  bool empty() const { return data_.empty(); }
  uint8_t& at(int row, int col, int ch = 0) { return data_[(static_cast<size_t>(row) * width_ + col) * C + ch]; }
  uint8_t at(int row, int col, int ch = 0) const {
    return data_[(static_cast<size_t>(row) * width_ + col) * C + ch];
  }
  // The C channels of pixel (row, col).
  const uint8_t* pixel(int row, int col) const { return &data_[(static_cast<size_t>(row) * width_ + col) * C]; }
  std::vector<uint8_t>& data() { return data_; }
  const std::vector<uint8_t>& data() const { return data_; }

 private:
  int width_ = 0;
  int height_ = 0;
  std::vector<uint8_t> data_;
};

using RgbImage = Image8<3>;
// Zero means excluded, anything else included.
using Mask = Image8<1>;

}  // namespace mvs2
