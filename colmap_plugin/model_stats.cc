#include "colmap_plugin/model_stats.h"

#include <algorithm>
#include <cctype>
#include <iomanip>
#include <sstream>

#include "colmap_plugin/binary_io.h"
#include "core/error.h"
#include "core/file_io.h"

namespace mvs2 {
namespace colmap {

ModelStats ComputeModelStats(const Reconstruction& model, const DepthRangeOptions& depth_options) {
  ModelStats stats;
  for (const auto& [camera_id, camera] : model.cameras) stats.cameras.emplace_back(camera_id, camera.ToString());
  const std::vector<DepthRange> ranges =
      model.images.empty() ? std::vector<DepthRange>() : ComputeDepthRanges(model, depth_options, nullptr, &stats.warnings);
  for (size_t i = 0; i < model.images.size(); ++i) {
    const Image& image = model.images[i];
    ImageStats image_stats;
    image_stats.image_id = image.image_id;
    image_stats.name = image.name;
    image_stats.camera_id = image.camera_id;
    image_stats.num_points2D = image.points2D.size();
    for (const Point2D& point : image.points2D) image_stats.num_observations += point.HasPoint3D() ? 1 : 0;
    image_stats.depth_range = ranges[i];
    stats.num_observations += image_stats.num_observations;
    stats.images.push_back(image_stats);
  }
  stats.num_points3D = model.points3D.size();
  size_t track_sum = 0, num_errors = 0;
  double error_sum = 0.0;
  for (const Point3D& point : model.points3D) {
    track_sum += point.track.size();
    if (point.error >= 0) {
      error_sum += point.error;
      ++num_errors;
    }
  }
  stats.mean_track_length = model.points3D.empty() ? 0.0 : static_cast<double>(track_sum) / model.points3D.size();
  stats.mean_observations_per_image =
      model.images.empty() ? 0.0 : static_cast<double>(stats.num_observations) / model.images.size();
  stats.mean_reprojection_error = num_errors == 0 ? 0.0 : error_sum / num_errors;
  return stats;
}

std::string FormatModelStats(const ModelStats& stats) {
  std::ostringstream out;
  out << std::fixed << std::setprecision(4);
  out << "Cameras: " << stats.cameras.size() << "\n"
      << "Registered images: " << stats.images.size() << "\n"
      << "Points: " << stats.num_points3D << "\n"
      << "Observations: " << stats.num_observations << "\n"
      << "Mean track length: " << stats.mean_track_length << "\n"
      << "Mean observations per image: " << stats.mean_observations_per_image << "\n"
      << "Mean reprojection error: " << stats.mean_reprojection_error << " px\n";
  for (const auto& [camera_id, description] : stats.cameras) out << "camera " << camera_id << ": " << description << "\n";
  for (const ImageStats& image : stats.images) {
    const char* source = image.depth_range.source == DepthRange::Source::kObserved    ? ""
                         : image.depth_range.source == DepthRange::Source::kProjected ? " (fallback: projected points)"
                                                                                      : " (fallback: other views)";
    out << "image " << image.image_id << " " << image.name << ": camera " << image.camera_id << ", "
        << image.num_observations << "/" << image.num_points2D << " points2D with 3D, depth range ["
        << image.depth_range.depth_min << ", " << image.depth_range.depth_max << "]" << source << "\n";
  }
  for (const std::string& warning : stats.warnings) out << "warning: " << warning << "\n";
  return out.str();
}

ConvertType ParseConvertType(const std::string& type) {
  std::string upper = type;
  std::transform(upper.begin(), upper.end(), upper.begin(), [](unsigned char c) { return std::toupper(c); });
  if (upper == "BIN") return ConvertType::kBin;
  if (upper == "TXT") return ConvertType::kTxt;
  if (upper == "PLY") return ConvertType::kPly;
  MVS2_THROW("--output_type must be BIN, TXT or PLY, got '" << type << "'");
}

void ExportPointsPly(const Reconstruction& model, const std::string& path) {
  WriteFileAtomic(path, [&](std::ostream& out) {
    out << "ply\nformat binary_little_endian 1.0\nelement vertex " << model.points3D.size() << "\n"
        << "property float x\nproperty float y\nproperty float z\n"
        << "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n";
    for (const Point3D& point : model.points3D) {
      for (int k = 0; k < 3; ++k) internal::WriteBinary<float>(out, static_cast<float>(point.xyz[k]));
      for (int k = 0; k < 3; ++k) internal::WriteBinary<uint8_t>(out, point.rgb[k]);
    }
  });
}

void ConvertModel(const std::string& input_path, const std::string& output_path, ConvertType type) {
  const Reconstruction model = ReadSparseModel(input_path);
  switch (type) {
    case ConvertType::kBin:
      WriteSparseModel(model, output_path, ModelFormat::kBinary);
      break;
    case ConvertType::kTxt:
      WriteSparseModel(model, output_path, ModelFormat::kText);
      break;
    case ConvertType::kPly:
      ExportPointsPly(model, output_path);
      break;
  }
}

}  // namespace colmap
}  // namespace mvs2
