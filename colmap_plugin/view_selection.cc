#include "colmap_plugin/view_selection.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <unordered_map>

#include "core/error.h"
#include "core/file_io.h"

namespace mvs2 {
namespace colmap {

void ViewSelectionOptions::Check() const {
  MVS2_CHECK(num_neighbors >= 1, "ViewSelectionOptions: num_neighbors must be at least 1, got " << num_neighbors);
  MVS2_CHECK(min_score >= 0 && std::isfinite(min_score),
             "ViewSelectionOptions: min_score must be finite and non-negative, got " << min_score);
  MVS2_CHECK(angle_prior_deg > 0 && angle_prior_deg < 180,
             "ViewSelectionOptions: angle_prior_deg must be in (0, 180), got " << angle_prior_deg);
  MVS2_CHECK(sigma_below_deg > 0, "ViewSelectionOptions: sigma_below_deg must be positive, got " << sigma_below_deg);
  MVS2_CHECK(sigma_above_deg > 0, "ViewSelectionOptions: sigma_above_deg must be positive, got " << sigma_above_deg);
}

double TriangulationAngleScore(double angle_deg, const ViewSelectionOptions& options) {
  const double d = angle_deg - options.angle_prior_deg;
  const double sigma = angle_deg <= options.angle_prior_deg ? options.sigma_below_deg : options.sigma_above_deg;
  return std::exp(-d * d / (2 * sigma * sigma));
}

std::vector<std::vector<ViewNeighbor>> ScoreViewPairs(const Reconstruction& model, const ViewSelectionOptions& options) {
  options.Check();
  const size_t n = model.images.size();
  std::unordered_map<uint32_t, int> index_of;
  std::vector<Eigen::Vector3d> centers(n);
  for (size_t i = 0; i < n; ++i) {
    index_of[model.images[i].image_id] = static_cast<int>(i);
    centers[i] = model.images[i].pose.center();
  }
  // Dense n x n accumulators: view sets for MVS are at most a few thousand images.
  std::vector<double> score(n * n, 0.0);
  std::vector<int> shared(n * n, 0);
  std::vector<int> views;
  for (const Point3D& point : model.points3D) {
    views.clear();
    for (const TrackElement& element : point.track) {
      const auto it = index_of.find(element.image_id);
      MVS2_CHECK(it != index_of.end(), "point3D " << point.point3D_id << ": track names image " << element.image_id
                                                  << ", which is not in the model");
      views.push_back(it->second);
    }
    // An image may observe a point twice (two features); count the pair once.
    std::sort(views.begin(), views.end());
    views.erase(std::unique(views.begin(), views.end()), views.end());
    for (size_t a = 0; a < views.size(); ++a) {
      const Eigen::Vector3d ray_a = (centers[views[a]] - point.xyz).normalized();
      for (size_t b = a + 1; b < views.size(); ++b) {
        const Eigen::Vector3d ray_b = (centers[views[b]] - point.xyz).normalized();
        const double angle = std::atan2(ray_a.cross(ray_b).norm(), ray_a.dot(ray_b)) * 180.0 / M_PI;
        const double g = TriangulationAngleScore(angle, options);
        for (const auto& [i, j] : {std::make_pair(views[a], views[b]), std::make_pair(views[b], views[a])}) {
          score[i * n + j] += g;
          shared[i * n + j] += 1;
        }
      }
    }
  }
  std::vector<std::vector<ViewNeighbor>> result(n);
  for (size_t i = 0; i < n; ++i) {
    for (size_t j = 0; j < n; ++j) {
      if (shared[i * n + j] > 0) result[i].push_back({static_cast<int>(j), score[i * n + j], shared[i * n + j]});
    }
    std::stable_sort(result[i].begin(), result[i].end(),
                     [](const ViewNeighbor& a, const ViewNeighbor& b) { return a.score > b.score; });
  }
  return result;
}

std::vector<std::vector<ViewNeighbor>> SelectViews(const Reconstruction& model, const ViewSelectionOptions& options) {
  std::vector<std::vector<ViewNeighbor>> all = ScoreViewPairs(model, options);
  for (std::vector<ViewNeighbor>& candidates : all) {
    candidates.erase(std::remove_if(candidates.begin(), candidates.end(),
                                    [&](const ViewNeighbor& v) { return v.score < options.min_score; }),
                     candidates.end());
    if (static_cast<int>(candidates.size()) > options.num_neighbors) candidates.resize(options.num_neighbors);
  }
  return all;
}

std::vector<PatchMatchEntry> ToPatchMatchEntries(const Reconstruction& model,
                                                 const std::vector<std::vector<ViewNeighbor>>& neighbors,
                                                 std::vector<std::string>* skipped) {
  MVS2_CHECK_EQ(neighbors.size(), model.images.size(), "one neighbour list per image is needed");
  std::vector<PatchMatchEntry> entries;
  for (size_t i = 0; i < neighbors.size(); ++i) {
    if (neighbors[i].empty()) {
      if (skipped != nullptr) skipped->push_back(model.images[i].name);
      continue;
    }
    PatchMatchEntry entry;
    entry.ref_image = model.images[i].name;
    for (const ViewNeighbor& neighbor : neighbors[i]) entry.src_images.push_back(model.images.at(neighbor.image).name);
    entries.push_back(std::move(entry));
  }
  return entries;
}

std::vector<std::vector<int>> NeighborsFromPatchMatchConfig(const Reconstruction& model,
                                                            const std::vector<PatchMatchEntry>& entries,
                                                            const ViewSelectionOptions& options,
                                                            const std::string& source) {
  std::unordered_map<std::string, int> index_of;
  for (size_t i = 0; i < model.images.size(); ++i) index_of[model.images[i].name] = static_cast<int>(i);
  auto find = [&](const std::string& name, const std::string& role) {
    const auto it = index_of.find(name);
    MVS2_CHECK(it != index_of.end(), source << ": " << role << " '" << name << "' is not an image of the sparse model");
    return it->second;
  };
  std::vector<std::vector<ViewNeighbor>> scored;
  std::vector<std::vector<int>> result(model.images.size());
  std::vector<bool> seen(model.images.size(), false);
  for (const PatchMatchEntry& entry : entries) {
    const int ref = find(entry.ref_image, "reference image");
    MVS2_CHECK(!seen[ref], source << ": reference image '" << entry.ref_image << "' is listed twice");
    seen[ref] = true;
    std::vector<int>& out = result[ref];
    switch (entry.kind) {
      case PatchMatchEntry::Kind::kList:
        for (const std::string& name : entry.src_images) {
          const int src = find(name, "source image of '" + entry.ref_image + "'");
          MVS2_CHECK(src != ref, source << ": image '" << name << "' is listed as its own source");
          if (std::find(out.begin(), out.end(), src) == out.end()) out.push_back(src);
        }
        break;
      case PatchMatchEntry::Kind::kAll:
        for (size_t j = 0; j < model.images.size(); ++j) {
          if (static_cast<int>(j) != ref) out.push_back(static_cast<int>(j));
        }
        break;
      case PatchMatchEntry::Kind::kAuto:
        if (scored.empty()) scored = ScoreViewPairs(model, options);
        for (const ViewNeighbor& neighbor : scored[ref]) {
          if (static_cast<int>(out.size()) >= entry.auto_count) break;
          out.push_back(neighbor.image);
        }
        break;
    }
  }
  return result;
}

std::vector<std::vector<int>> NeighborIndices(const std::vector<std::vector<ViewNeighbor>>& neighbors) {
  std::vector<std::vector<int>> indices(neighbors.size());
  for (size_t i = 0; i < neighbors.size(); ++i) {
    for (const ViewNeighbor& n : neighbors[i]) indices[i].push_back(n.image);
  }
  return indices;
}

ViewSet MakeViewSet(const Reconstruction& model, const std::vector<std::vector<int>>& neighbors,
                    const DepthRangeOptions& depth_options, std::ostream* log) {
  MVS2_CHECK_EQ(neighbors.size(), model.images.size(), "MakeViewSet needs one neighbour list per image");
  ViewSet views = ToViewSet(model);
  const std::vector<DepthRange> ranges = ComputeDepthRanges(model, depth_options, log);
  for (size_t i = 0; i < views.size(); ++i) {
    views[i].depth_min = ranges[i].depth_min;
    views[i].depth_max = ranges[i].depth_max;
    views[i].neighbors = neighbors[i];
  }
  views.Check();
  return views;
}

WorkspaceViewSelection SelectWorkspaceViews(const std::string& workspace_path, const ViewSelectionOptions& options,
                                            bool overwrite) {
  return SelectWorkspaceViews(ReadSparseModel(workspace_path + "/sparse"), workspace_path, options, overwrite);
}

WorkspaceViewSelection SelectWorkspaceViews(const Reconstruction& model, const std::string& workspace_path,
                                            const ViewSelectionOptions& options, bool overwrite) {
  WorkspaceViewSelection selection;
  selection.config_path = workspace_path + "/stereo/patch-match.cfg";
  if (!overwrite && std::filesystem::exists(selection.config_path)) {
    const std::vector<PatchMatchEntry> entries = ReadPatchMatchConfig(selection.config_path);
    const bool undistorter_default =
        std::all_of(entries.begin(), entries.end(),
                    [](const PatchMatchEntry& e) { return e.kind == PatchMatchEntry::Kind::kAuto; });
    if (!undistorter_default) {
      selection.neighbors = NeighborsFromPatchMatchConfig(model, entries, options, selection.config_path);
      selection.from_user_config = true;
      return selection;
    }
  }
  const std::vector<std::vector<ViewNeighbor>> selected = SelectViews(model, options);
  selection.neighbors = NeighborIndices(selected);
  CreateDirectories(workspace_path + "/stereo");
  WritePatchMatchConfig(selection.config_path, ToPatchMatchEntries(model, selected, &selection.skipped));
  return selection;
}

}  // namespace colmap
}  // namespace mvs2
