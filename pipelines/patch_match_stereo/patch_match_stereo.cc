#include "pipelines/patch_match_stereo/patch_match_stereo.h"

#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <iostream>
#include <sstream>

#include <opencv2/imgproc.hpp>

#include "colmap_plugin/dense_io.h"
#include "colmap_plugin/depth_range.h"
#include "colmap_plugin/sparse_model.h"
#include "colmap_plugin/view_selection.h"
#include "core/depth_geometry.h"
#include "core/error.h"
#include "core/file_io.h"
#include "core/hash.h"
#include "core/progress.h"
#include "network/adaptation.h"
#include "network/default_weights.h"
#include "network/scene_inference.h"

namespace fs = std::filesystem;

namespace mvs2 {

void PatchMatchStereoOptions::Check() const {
  MVS2_CHECK(!workspace_path.empty(), "patch_match_stereo: --workspace_path is required");
  MVS2_CHECK(workspace_format == "COLMAP",
             "patch_match_stereo: only --workspace_format COLMAP is supported, got '" << workspace_format << "'");
  MVS2_CHECK(max_image_size == -1 || max_image_size >= 16,
             "patch_match_stereo: --PatchMatchStereo.max_image_size must be -1 or at least 16, got " << max_image_size);
  MVS2_CHECK(num_depths == 0 || num_depths >= 2,
             "patch_match_stereo: --num_depths must be 0 (the checkpoint's) or at least 2, got " << num_depths);
  MVS2_CHECK(num_views >= 0, "patch_match_stereo: --num_views must be 0 (the checkpoint's) or at least 1, got "
                                 << num_views);
  MVS2_CHECK(adapt_iters >= 0, "patch_match_stereo: --adapt_iters must not be negative, got " << adapt_iters);
  MVS2_CHECK(num_threads == -1 || num_threads >= 1,
             "patch_match_stereo: --num_threads must be -1 (all cores) or at least 1, got " << num_threads);
}

namespace {

std::string ConfidencePath(const std::string& workspace, const std::string& name) {
  return (fs::path(workspace) / "stereo" / "confidence_maps" / (name + ".bin")).string();
}

std::string OcclusionPath(const std::string& workspace, const std::string& name) {
  return (fs::path(workspace) / "stereo" / "occlusion_maps" / (name + ".bin")).string();
}

// The maps of the first pass (network) and of the second (geometric filter) of one image.
std::vector<std::string> RawMapPaths(const std::string& ws, const std::string& name) {
  return {colmap::MapPath(ws, name, colmap::MapKind::kDepth, "photometric"),
          colmap::MapPath(ws, name, colmap::MapKind::kNormal, "photometric"), ConfidencePath(ws, name)};
}

std::vector<std::string> GeometricMapPaths(const std::string& ws, const std::string& name) {
  return {colmap::MapPath(ws, name, colmap::MapKind::kDepth, "geometric"),
          colmap::MapPath(ws, name, colmap::MapKind::kNormal, "geometric"), OcclusionPath(ws, name)};
}

bool AllExist(const std::vector<std::string>& paths) {
  for (const std::string& path : paths)
    if (!fs::is_regular_file(path)) return false;
  return true;
}

// The image the network sees: the workspace image, resized to the view's (possibly downscaled) camera.
RgbImage LoadImage(const std::string& path, const Camera& camera) {
  RgbImage image = colmap::ReadImage(path);
  if (image.width() == camera.width() && image.height() == camera.height()) return image;
  RgbImage resized(camera.width(), camera.height());
  const cv::Mat src(image.height(), image.width(), CV_8UC3, image.data().data());
  cv::Mat dst(resized.height(), resized.width(), CV_8UC3, resized.data().data());
  cv::resize(src, dst, dst.size(), 0, 0, cv::INTER_AREA);
  return resized;
}

// Image names may hold folders ("sub/0001.png"): the maps' folders are made as needed.
void WriteMap(const std::string& path, const DepthMap& map) {
  CreateDirectories(fs::path(path).parent_path().string());
  colmap::WriteDepthMap(path, map);
}

void WriteMap(const std::string& path, const NormalMap& map) {
  CreateDirectories(fs::path(path).parent_path().string());
  colmap::WriteNormalMap(path, map);
}

// Self-supervised adaptation (network/adaptation.h): fine-tunes a copy of `weights` on this scene's own view
// groups and returns the adapted checkpoint, WORKSPACE/stereo/mvs2_adapted.pt. The record beside it (written
// after the checkpoint) names the source weights' content hash and the settings; a rerun with the same ones
// reuses the checkpoint instead of adapting again.
std::string AdaptToScene(const std::string& ws, const std::string& weights, const ViewSet& views,
                         const PatchMatchStereoOptions& options, double* seconds, std::ostream* log) {
  const fs::path adapted = fs::path(ws) / "stereo" / "mvs2_adapted.pt";
  const fs::path record = fs::path(ws) / "stereo" / "mvs2_adapted.txt";
  network::AdaptationOptions adapt;
  adapt.iterations = options.adapt_iters;
  adapt.device = options.device;
  adapt.num_threads = options.num_threads;
  std::ostringstream settings;
  settings << "weights_hash=" << HexDigest(Fnv1a64(ReadFile(weights))) << "\niterations=" << adapt.iterations
           << "\ncrop=" << adapt.crop_width << "x" << adapt.crop_height << "\nlearning_rate=" << adapt.learning_rate
           << "\nseed=" << adapt.seed << "\nmax_image_size="
           << options.max_image_size << "\nloss:\n" << adapt.loss.ToText() << "\n";
  if (!options.overwrite && fs::is_regular_file(adapted) && fs::is_regular_file(record) &&
      ReadFile(record.string()) == settings.str()) {
    if (log != nullptr) *log << "patch_match_stereo: reusing the adapted weights " << adapted.string() << std::endl;
    return adapted.string();
  }
  fs::remove(record);
  const std::vector<View>& adapt_views = views.views();
  std::vector<RgbImage> images;
  images.reserve(adapt_views.size());
  for (const View& view : adapt_views) {
    images.push_back(LoadImage((fs::path(ws) / "images" / view.name).string(), view.camera));
  }
  if (log != nullptr) {
    *log << "patch_match_stereo: adapting " << weights << " to this scene: " << adapt.iterations << " steps on "
         << adapt.crop_width << "x" << adapt.crop_height << " crops of " << adapt_views.size() << " images"
         << std::endl;
  }
  const network::AdaptationReport report = network::AdaptModel(weights, adapt_views, images, adapt, adapted.string());
  *seconds = report.seconds;
  if (log != nullptr && !report.losses.empty()) {
    *log << "patch_match_stereo: adapted in " << Progress::FormatDuration(report.seconds) << ", loss "
         << report.losses.front().front().second << " -> " << report.losses.back().front().second << std::endl;
  }
  WriteTextFileAtomic(record.string(), settings.str());
  return adapted.string();
}

double PeakRssGb() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return usage.ru_maxrss / (1024.0 * 1024.0);  // KiB on Linux
}

}  // namespace

PatchMatchStereoSummary RunPatchMatchStereo(const PatchMatchStereoOptions& options) {
  options.Check();
  const auto start = std::chrono::steady_clock::now();
  const std::string& ws = options.workspace_path;
  MVS2_CHECK(fs::is_directory(ws), ws << ": the workspace folder does not exist");
  MVS2_CHECK(fs::is_directory(fs::path(ws) / "images"),
             ws << ": not a COLMAP dense workspace (no images/ folder; run colmap image_undistorter first)");
  const std::string weights = options.weights.empty() ? network::DefaultWeightsPath() : options.weights;
  MVS2_CHECK(fs::is_regular_file(weights), weights << ": the network weights file does not exist");
  std::ostream* log = options.verbose ? &std::cout : nullptr;

  const colmap::Reconstruction model = colmap::ReadSparseModel((fs::path(ws) / "sparse").string());
  const colmap::WorkspaceViewSelection selection = colmap::SelectWorkspaceViews(ws, colmap::ViewSelectionOptions());
  ViewSet views = colmap::MakeViewSet(model, selection.neighbors, colmap::DepthRangeOptions(), log);
  if (options.max_image_size > 0) {
    for (size_t v = 0; v < views.size(); ++v) views[v].camera = views[v].camera.scaled_to_max_size(options.max_image_size);
  }

  PatchMatchStereoSummary summary;
  std::vector<int> references;
  for (size_t v = 0; v < views.size(); ++v) {
    if (views[v].neighbors.empty()) {
      summary.skipped.push_back(views[v].name + ": no neighbour view in " + selection.config_path);
      continue;
    }
    references.push_back(static_cast<int>(v));
  }
  for (const std::string& s : summary.skipped) std::cout << "patch_match_stereo: skipped " << s << std::endl;
  MVS2_CHECK(!references.empty(), ws << ": no image has a neighbour view to match against");

  std::vector<int> raw_todo, geometric_todo;
  for (const int v : references) {
    const std::string& name = views[v].name;
    const bool raw_done = !options.overwrite && AllExist(RawMapPaths(ws, name));
    const bool geometric_done = !options.geom_consistency || (raw_done && AllExist(GeometricMapPaths(ws, name)));
    if (!raw_done) raw_todo.push_back(v);
    if (!geometric_done) geometric_todo.push_back(v);
    if (raw_done && geometric_done) ++summary.num_resumed;
  }
  summary.num_images = static_cast<int>(references.size());
  if (summary.num_resumed > 0 && log != nullptr) {
    *log << "patch_match_stereo: " << summary.num_resumed << " of " << references.size()
         << " images already have all their maps (resumed; --overwrite recomputes them)" << std::endl;
  }

  for (const char* dir : {"depth_maps", "normal_maps", "confidence_maps", "occlusion_maps"}) {
    CreateDirectories((fs::path(ws) / "stereo" / dir).string());
  }
  if (!raw_todo.empty() || !geometric_todo.empty()) {
    network::SceneInferenceOptions inference_options;
    inference_options.checkpoint_path =
        options.adapt_iters > 0 && !raw_todo.empty()
            ? AdaptToScene(ws, weights, views, options, &summary.adapt_seconds, log)
            : weights;
    inference_options.device = options.device;
    inference_options.num_threads = options.num_threads;
    inference_options.num_depths = options.num_depths;
    inference_options.num_views = options.num_views;
    inference_options.memory_budget_gb = options.memory_budget_gb;
    inference_options.verbose = options.verbose;
    network::SceneInference inference(inference_options);

    if (!raw_todo.empty()) {
      const network::ImageLoader images = [&](int v) {
        return LoadImage((fs::path(ws) / "images" / views[v].name).string(), views[v].camera);
      };
      inference.PredictRaw(views, raw_todo, images, [&](int v, network::RawViewDepth&& result) {
        const std::string& name = views[v].name;
        WriteMap(colmap::MapPath(ws, name, colmap::MapKind::kDepth, "photometric"), result.depth);
        WriteMap(colmap::MapPath(ws, name, colmap::MapKind::kNormal, "photometric"),
                               NormalsFromDepth(result.depth, views[v].camera));
        // Written last: its presence marks the first pass of this image as complete.
        WriteMap(ConfidencePath(ws, name), result.confidence);
      });
    }
    if (!geometric_todo.empty()) {
      const network::DepthLoader raw_depths = [&](int v) {
        const std::string path = colmap::MapPath(ws, views[v].name, colmap::MapKind::kDepth, "photometric");
        if (!fs::is_regular_file(path)) return DepthMap();
        DepthMap depth = colmap::ReadDepthMap(path);
        MVS2_CHECK(depth.width() == views[v].camera.width() && depth.height() == views[v].camera.height(),
                   path << ": map is " << depth.width() << "x" << depth.height() << ", but the image is "
                        << views[v].camera.width() << "x" << views[v].camera.height()
                        << " at this max_image_size (rerun with --overwrite)");
        return depth;
      };
      inference.FilterGeometric(views, geometric_todo, raw_depths, [&](int v, network::GeometricViewDepth&& result) {
        const std::string& name = views[v].name;
        WriteMap(colmap::MapPath(ws, name, colmap::MapKind::kDepth, "geometric"), result.depth);
        WriteMap(colmap::MapPath(ws, name, colmap::MapKind::kNormal, "geometric"),
                               NormalsFromDepth(result.depth, views[v].camera));
        WriteMap(OcclusionPath(ws, name), result.occlusion);
      });
    }
    const network::SceneInferenceStats& stats = inference.stats();
    if (log != nullptr && stats.num_references > 0) {
      *log << "patch_match_stereo: " << stats.num_references << " references in "
           << Progress::FormatDuration(stats.raw_seconds) << " (features " << stats.feature_computations
           << " computed, " << stats.feature_cache_hits << " cached; fewest planes warped at once "
           << stats.min_plane_chunk << " of " << inference.network_options().num_depths << ")" << std::endl;
    }
  }

  std::vector<std::string> names;
  for (const int v : references) names.push_back(views[v].name);
  colmap::WriteFusionConfig((fs::path(ws) / "stereo" / "fusion.cfg").string(), names);
  summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  summary.peak_memory_gb = PeakRssGb();
  return summary;
}

}  // namespace mvs2
