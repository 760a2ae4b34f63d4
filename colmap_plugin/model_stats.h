// What `mvs2 model_info` prints and `mvs2 model_converter` does, as typed functions.
#pragma once

#include <string>
#include <vector>

#include "colmap_plugin/depth_range.h"
#include "colmap_plugin/sparse_model.h"

namespace mvs2 {
namespace colmap {

struct ImageStats {
  uint32_t image_id = 0;
  std::string name;
  uint32_t camera_id = 0;
  size_t num_points2D = 0;
  size_t num_observations = 0;  // 2D points with a 3D point
  DepthRange depth_range;
};

struct ModelStats {
  std::vector<std::pair<uint32_t, std::string>> cameras;  // (camera_id, Camera::ToString())
  std::vector<ImageStats> images;                        // registered images, in file order
  size_t num_points3D = 0;
  size_t num_observations = 0;
  double mean_track_length = 0.0;
  double mean_observations_per_image = 0.0;
  double mean_reprojection_error = 0.0;  // over points with a computed (non-negative) error
  std::vector<std::string> warnings;     // from the depth ranges
};

ModelStats ComputeModelStats(const Reconstruction& model, const DepthRangeOptions& depth_options = {});
// Human-readable report, one fact per line ("Registered images: 16"), then one line per camera and image.
std::string FormatModelStats(const ModelStats& stats);

enum class ConvertType { kBin, kTxt, kPly };
// "BIN", "TXT", "PLY" (any case); throws naming the value otherwise.
ConvertType ParseConvertType(const std::string& type);

// The sparse points as colmap model_converter --output_type PLY writes them: binary little-endian PLY with
// float x y z and uchar red green blue (atomic).
void ExportPointsPly(const Reconstruction& model, const std::string& path);

// Reads the model at input_path and writes it as BIN or TXT into the folder output_path, or as a PLY file.
void ConvertModel(const std::string& input_path, const std::string& output_path, ConvertType type);

}  // namespace colmap
}  // namespace mvs2
