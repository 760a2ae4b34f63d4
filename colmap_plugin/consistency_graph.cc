#include "colmap_plugin/consistency_graph.h"

#include <cctype>
#include <cstdlib>
#include <cstring>
#include <fstream>

#include "core/error.h"
#include "core/file_io.h"

namespace mvs2 {
namespace colmap {

ConsistencyGraph::ConsistencyGraph(int width, int height) : width_(width), height_(height) {
  MVS2_CHECK(width > 0 && height > 0, "consistency graph: size must be positive, got " << width << "x" << height);
}

void ConsistencyGraph::Add(int row, int col, const std::vector<int>& images) {
  MVS2_CHECK(row >= 0 && row < height_ && col >= 0 && col < width_,
             "consistency graph: pixel (row " << row << ", col " << col << ") is outside " << width_ << "x" << height_);
  const int64_t pixel = static_cast<int64_t>(row) * width_ + col;
  MVS2_CHECK(pixel > last_pixel_, "consistency graph: pixel (row " << row << ", col " << col
                                                                   << ") added after a later one or twice");
  MVS2_CHECK(!images.empty(), "consistency graph: pixel (row " << row << ", col " << col << ") has no image");
  data_.push_back(col);
  data_.push_back(row);
  data_.push_back(static_cast<int32_t>(images.size()));
  for (const int image : images) {
    MVS2_CHECK(image >= 0, "consistency graph: pixel (row " << row << ", col " << col << "): image index " << image);
    data_.push_back(image);
  }
  last_pixel_ = pixel;
  ++num_pixels_;
}

std::vector<int> ConsistencyGraph::ImagesAt(int row, int col) const {
  for (size_t i = 0; i + 2 < data_.size(); i += 3 + static_cast<size_t>(data_[i + 2])) {
    if (data_[i] == col && data_[i + 1] == row && data_[i + 2] > 0) {
      return std::vector<int>(data_.begin() + static_cast<std::ptrdiff_t>(i) + 3,
                              data_.begin() + static_cast<std::ptrdiff_t>(i) + 3 + data_[i + 2]);
    }
  }
  return {};
}

ConsistencyGraph ConsistencyGraph::FromData(int width, int height, std::vector<int32_t> data, const std::string& source) {
  ConsistencyGraph graph(width, height);
  // Byte offsets in messages count from the first value after the header.
  for (size_t i = 0; i < data.size();) {
    MVS2_CHECK(i + 3 <= data.size(), source << ": record at value " << i << " (byte " << 4 * i
                                            << " after the header) is cut off: the file ends inside it");
    const int32_t col = data[i], row = data[i + 1], n = data[i + 2];
    MVS2_CHECK(col >= 0 && col < width && row >= 0 && row < height,
               source << ": record at byte " << 4 * i << " after the header: pixel (row " << row << ", col " << col
                      << ") is outside the " << width << "x" << height << " image");
    MVS2_CHECK(n >= 0 && static_cast<size_t>(n) <= data.size() - i - 3,
               source << ": record at byte " << 4 * i << " after the header (row " << row << ", col " << col
                      << ") claims " << n << " images, but " << data.size() - i - 3 << " values follow");
    for (int32_t k = 0; k < n; ++k) {
      MVS2_CHECK(data[i + 3 + k] >= 0, source << ": record at byte " << 4 * i << " after the header (row " << row
                                              << ", col " << col << "): image index " << data[i + 3 + k]);
    }
    if (n > 0) ++graph.num_pixels_;
    i += 3 + static_cast<size_t>(n);
  }
  graph.data_ = std::move(data);
  return graph;
}

ConsistencyGraph ReadConsistencyGraph(const std::string& path) {
  const std::string bytes = ReadFile(path);
  // "W&H&D&" with decimal fields; COLMAP writes depth 1 (the field is unused).
  size_t pos = 0;
  long long values[3];
  const char* names[] = {"width", "height", "depth"};
  for (int k = 0; k < 3; ++k) {
    const size_t begin = pos;
    while (pos < bytes.size() && pos - begin < 12 && std::isdigit(static_cast<unsigned char>(bytes[pos]))) ++pos;
    MVS2_CHECK(pos > begin && pos < bytes.size() && bytes[pos] == '&',
               path << ": not a COLMAP consistency graph: the header must be W&H&1& (decimal), the " << names[k]
                    << " field at byte " << begin << " is not a number followed by '&'");
    values[k] = std::atoll(bytes.substr(begin, pos - begin).c_str());
    ++pos;
  }
  MVS2_CHECK(values[0] > 0 && values[1] > 0 && values[0] <= (1 << 20) && values[1] <= (1 << 20) && values[2] > 0,
             path << ": consistency graph header " << values[0] << "&" << values[1] << "&" << values[2]
                  << "& is not valid");
  const size_t payload = bytes.size() - pos;
  MVS2_CHECK(payload % sizeof(int32_t) == 0,
             path << ": " << payload << " bytes after the header, not a whole number of int32 values");
  std::vector<int32_t> data(payload / sizeof(int32_t));
  if (!data.empty()) std::memcpy(data.data(), bytes.data() + pos, payload);
  return ConsistencyGraph::FromData(static_cast<int>(values[0]), static_cast<int>(values[1]), std::move(data), path);
}

void WriteConsistencyGraph(const std::string& path, const ConsistencyGraph& graph) {
  MVS2_CHECK(graph.width() > 0 && graph.height() > 0, path << ": refusing to write a consistency graph of no size");
  WriteFileAtomic(path, [&](std::ostream& out) {
    out << graph.width() << "&" << graph.height() << "&" << 1 << "&";
    out.write(reinterpret_cast<const char*>(graph.data().data()),
              static_cast<std::streamsize>(graph.data().size() * sizeof(int32_t)));
  });
}

}  // namespace colmap
}  // namespace mvs2
