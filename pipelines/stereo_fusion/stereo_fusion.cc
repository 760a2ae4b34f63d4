#include "pipelines/stereo_fusion/stereo_fusion.h"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <numeric>

#include "colmap_plugin/dense_io.h"
#include "colmap_plugin/sparse_model.h"
#include "colmap_plugin/view_selection.h"
#include "core/depth_geometry.h"
#include "core/error.h"

namespace fs = std::filesystem;

namespace mvs2 {

void StereoFusionOptions::Check() const {
  MVS2_CHECK(!workspace_path.empty(), "stereo_fusion: --workspace_path is required");
  MVS2_CHECK(input_type == "geometric" || input_type == "photometric",
             "stereo_fusion: --input_type must be geometric or photometric, got '" << input_type << "'");
  MVS2_CHECK_GE(check_num_images, 1, "stereo_fusion: --StereoFusion.check_num_images");
  fusion.Check();
  filters.Check();
}

Eigen::AlignedBox3d ReadBoundingBox(const std::string& path) {
  std::ifstream in(path);
  MVS2_CHECK(in.is_open(), path << ": cannot open the bounding box file");
  Eigen::Vector3d lo, hi;
  MVS2_CHECK(static_cast<bool>(in >> lo.x() >> lo.y() >> lo.z() >> hi.x() >> hi.y() >> hi.z()),
             path << ": expected six numbers 'min_x min_y min_z max_x max_y max_z'");
  MVS2_CHECK((lo.array() <= hi.array()).all(),
             path << ": the box minimum [" << lo.transpose() << "] exceeds its maximum [" << hi.transpose() << "]");
  return Eigen::AlignedBox3d(lo, hi);
}

namespace {

// For each fused image, the other fused images that share the most sparse points with it (COLMAP's
// neighbour choice for fusion), best first, ties to the earlier image, at most `max_neighbors`.
std::vector<std::vector<int>> NeighborsBySharedPoints(const colmap::Reconstruction& model,
                                                      const std::vector<int>& model_indices, int max_neighbors) {
  const std::vector<std::vector<colmap::ViewNeighbor>> pairs = colmap::ScoreViewPairs(model, {});
  std::vector<int> view_of_image(model.images.size(), -1);
  for (size_t v = 0; v < model_indices.size(); ++v) view_of_image[model_indices[v]] = static_cast<int>(v);
  std::vector<std::vector<int>> neighbors(model_indices.size());
  for (size_t v = 0; v < model_indices.size(); ++v) {
    std::vector<colmap::ViewNeighbor> shared;
    for (const colmap::ViewNeighbor& pair : pairs[model_indices[v]]) {
      if (pair.num_shared_points > 0 && view_of_image[pair.image] >= 0) shared.push_back(pair);
    }
    std::sort(shared.begin(), shared.end(), [&](const colmap::ViewNeighbor& a, const colmap::ViewNeighbor& b) {
      if (a.num_shared_points != b.num_shared_points) return a.num_shared_points > b.num_shared_points;
      return view_of_image[a.image] < view_of_image[b.image];
    });
    if (shared.size() > static_cast<size_t>(max_neighbors)) shared.resize(max_neighbors);
    for (const colmap::ViewNeighbor& pair : shared) neighbors[v].push_back(view_of_image[pair.image]);
  }
  return neighbors;
}

}  // namespace

StereoFusionSummary RunStereoFusion(const StereoFusionOptions& options) {
  options.Check();
  const std::string& workspace = options.workspace_path;
  MVS2_CHECK(fs::is_directory(workspace), workspace << ": the workspace folder does not exist");
  const colmap::Reconstruction model = colmap::ReadSparseModel((fs::path(workspace) / "sparse").string());
  StereoFusionSummary summary;
  summary.output_path = options.output_path.empty() ? (fs::path(workspace) / "fused.ply").string() : options.output_path;

  const std::string fusion_cfg = (fs::path(workspace) / "stereo" / "fusion.cfg").string();
  std::vector<std::string> names;
  if (fs::exists(fusion_cfg)) {
    names = colmap::ReadFusionConfig(fusion_cfg);
  } else {
    for (const colmap::Image& image : model.images) names.push_back(image.name);
    std::cout << "stereo_fusion: " << fusion_cfg << " not found, fusing all " << names.size() << " images"
              << std::endl;
  }

  ViewSet views;
  std::vector<int> model_indices;
  for (const std::string& name : names) {
    const int index = model.FindImageByName(name);
    MVS2_CHECK(index >= 0, fusion_cfg << ": image '" << name << "' is not in the sparse model");
    const std::string depth_path = colmap::MapPath(workspace, name, colmap::MapKind::kDepth, options.input_type);
    if (!fs::exists(depth_path)) {
      summary.skipped.push_back(name + ": no depth map " + depth_path);
      continue;
    }
    const colmap::Image& image = model.images[index];
    View view;
    view.name = name;
    view.camera = model.cameras.at(image.camera_id);
    view.pose = image.pose;
    views.Add(std::move(view));
    model_indices.push_back(index);
  }
  for (const std::string& skipped : summary.skipped) std::cout << "stereo_fusion: skipped " << skipped << std::endl;
  MVS2_CHECK(!views.empty(), workspace << ": no image has a " << options.input_type << " depth map to fuse");

  const auto neighbors = NeighborsBySharedPoints(model, model_indices, options.check_num_images);
  for (size_t v = 0; v < views.size(); ++v) {
    views[v].neighbors = neighbors[v];
    if (neighbors[v].empty()) std::cout << "stereo_fusion: warning: image '" << views[v].name
                                        << "' shares no sparse point with another fused image" << std::endl;
  }

  fusion::FusionOptions fusion_options = options.fusion;
  if (!options.bbox_path.empty()) fusion_options.bounding_box = ReadBoundingBox(options.bbox_path);

  const fusion::MapLoader loader = [&](int v) {
    const std::string& name = views[v].name;
    fusion::ViewMaps maps;
    maps.depth = colmap::ReadDepthMap(colmap::MapPath(workspace, name, colmap::MapKind::kDepth, options.input_type));
    const std::string normal_path = colmap::MapPath(workspace, name, colmap::MapKind::kNormal, options.input_type);
    maps.normals = fs::exists(normal_path) ? colmap::ReadNormalMap(normal_path)
                                           : NormalsFromDepth(maps.depth, views[v].camera);
    const std::string image_path = (fs::path(workspace) / "images" / name).string();
    maps.image = colmap::ReadImage(image_path);
    if (fusion_options.min_confidence > 0) {
      maps.confidence = colmap::ReadDepthMap((fs::path(workspace) / "stereo" / "confidence_maps" / (name + ".bin")).string());
    }
    const std::string occlusion_path = (fs::path(workspace) / "stereo" / "occlusion_maps" / (name + ".bin")).string();
    if (!options.mask_path.empty()) {
      maps.mask = colmap::ReadMask((fs::path(options.mask_path) / (name + ".png")).string());
    }
    if (options.use_occlusion_maps && fs::exists(occlusion_path)) {
      const DepthMap occlusion = colmap::ReadDepthMap(occlusion_path);
      MVS2_CHECK(occlusion.width() == maps.depth.width() && occlusion.height() == maps.depth.height(),
                 occlusion_path << ": size " << occlusion.width() << "x" << occlusion.height()
                                << " differs from the depth map's " << maps.depth.width() << "x" << maps.depth.height());
      if (maps.mask.empty()) {
        maps.mask.Resize(occlusion.width(), occlusion.height(), 255);
      }
      MVS2_CHECK(maps.mask.width() == occlusion.width() && maps.mask.height() == occlusion.height(),
                 options.mask_path << "/" << name << ".png: a mask combined with occlusion maps must have the "
                                   << "depth map's size");
      for (int r = 0; r < occlusion.height(); ++r)
        for (int c = 0; c < occlusion.width(); ++c)
          if (occlusion.at(r, c) > 0.5f) maps.mask.at(r, c) = 0;
    }
    return maps;
  };

  PointCloud points = fusion::FuseDepthMaps(views, loader, fusion_options, &summary.stats);
  summary.num_images = views.size();
  summary.num_points_before_filters = points.size();
  // Fused-view indices to model image indices; the lists stay sorted when fusion.cfg follows the model's order.
  for (uint32_t& v : points.visibility) v = static_cast<uint32_t>(model_indices[v]);
  if (!std::is_sorted(model_indices.begin(), model_indices.end())) {
    for (size_t i = 0; i < points.size(); ++i) std::sort(points.VisibilityBegin(i), points.VisibilityEnd(i));
  }
  if (options.filters.Enabled()) points = fusion::FilterPoints(points, options.filters);
  summary.num_points = points.size();
  colmap::WriteFusedPly(summary.output_path, points);
  return summary;
}

}  // namespace mvs2
