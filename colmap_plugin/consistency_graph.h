// COLMAP's consistency graphs, stereo/consistency_graphs/NAME.{geometric,photometric}.bin (what
// `colmap patch_match_stereo --PatchMatchStereo.write_consistency_graph 1` writes; src/mvs/consistency_graph.cc
// and PatchMatchCuda::GetConsistencyGraph in COLMAP 3.8): for every pixel of a reference image, the source
// images it was found consistent with.
//
// File: ASCII "W&H&1&", then little-endian int32 values, one record per pixel with at least one consistent
// image, rows top to bottom and columns left to right: col, row, n, then the n image indices (indices into the
// sparse model's image list in file order, as COLMAP's mvs::Model numbers images and fused.ply.vis does), in
// the order of the reference's source list. Pixels with none have no record.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace mvs2 {
namespace colmap {

class ConsistencyGraph {
 public:
  ConsistencyGraph() = default;
  ConsistencyGraph(int width, int height);

  int width() const { return width_; }
  int height() const { return height_; }
  // Appends the record of pixel (row, col). Records must come in row-major order, each pixel once, with at least
  // one image; throws otherwise.
  void Add(int row, int col, const std::vector<int>& images);
  // The images consistent with pixel (row, col), empty when it has no record (a scan of the records).
  std::vector<int> ImagesAt(int row, int col) const;
  // Pixels that have a record.
  size_t NumPixels() const { return num_pixels_; }
  // The int32 values after the header, exactly as in the file.
  const std::vector<int32_t>& data() const { return data_; }
  // A graph from a file's values; checks every record as ReadConsistencyGraph documents, naming `source`.
  static ConsistencyGraph FromData(int width, int height, std::vector<int32_t> data, const std::string& source);

 private:
  int width_ = 0;
  int height_ = 0;
  size_t num_pixels_ = 0;
  int64_t last_pixel_ = -1;  // row * width + col of the last record
  std::vector<int32_t> data_;
};

// Reading checks the header and every record (pixel inside the image, n >= 0, the record inside the file,
// indices >= 0; COLMAP's own reader skips records with n = 0, so they are accepted and ignored here too) and
// throws naming the file, the byte offset and the value.
ConsistencyGraph ReadConsistencyGraph(const std::string& path);
// Atomic; creates no folders.
void WriteConsistencyGraph(const std::string& path, const ConsistencyGraph& graph);

}  // namespace colmap
}  // namespace mvs2
