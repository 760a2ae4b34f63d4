#include "pipelines/patch_match_stereo/patch_match_stereo.h"

#include <sys/resource.h>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <iomanip>
#include <iostream>
#include <list>
#include <sstream>
#include <unordered_map>

#include <opencv2/imgproc.hpp>

#include "colmap_plugin/consistency_graph.h"
#include "colmap_plugin/dense_io.h"
#include "colmap_plugin/depth_range.h"
#include "colmap_plugin/sparse_model.h"
#include "colmap_plugin/view_selection.h"
#include "core/depth_geometry.h"
#include "core/error.h"
#include "core/file_io.h"
#include "core/hash.h"
#include "core/progress.h"
#include "core/strings.h"
#include "network/adaptation.h"
#include "network/default_weights.h"
#include "network/depth_refinement.h"
#include "network/scene_inference.h"

namespace fs = std::filesystem;

namespace mvs2 {

namespace {

std::string Lower(std::string text) {
  std::transform(text.begin(), text.end(), text.begin(), [](unsigned char c) { return std::tolower(c); });
  return text;
}

// COLMAP's gpu_index: "-1", "K" or "K,L,..." (its CSVToVector<int>, each at least -1); throws naming the text.
std::vector<int> ParseGpuIndices(const std::string& text) {
  std::vector<int> indices;
  for (std::string item : SplitString(text, ',')) {
    item.erase(0, item.find_first_not_of(" \t"));
    item.erase(item.find_last_not_of(" \t") + 1);
    const int value = ParseInt(item).value_or(-2);
    MVS2_CHECK(value >= -1,
               "patch_match_stereo: --PatchMatchStereo.gpu_index must be -1, a GPU index or a comma-separated list "
               "of them, got '" << text << "'");
    indices.push_back(value);
  }
  MVS2_CHECK(!indices.empty(), "patch_match_stereo: --PatchMatchStereo.gpu_index must be -1, a GPU index or a "
                               "comma-separated list of them, got an empty value");
  return indices;
}

std::string FormatNumber(double value) {
  std::ostringstream out;
  out << value;
  return out.str();
}

}  // namespace

std::pair<int, int> ParseImageRange(const std::string& text) {
  const std::optional<std::pair<int, int>> range = ParseIntPair(text, ':');
  const bool ok = range.has_value();
  const int first = ok ? range->first : -1, last = ok ? range->second : -1;
  MVS2_CHECK(ok && first >= 0 && first < last,
             "patch_match_stereo: --image_range must be A:B with 0 <= A < B (references A to B-1), got '" << text
                                                                                                         << "'");
  return {first, last};
}

void PatchMatchStereoOptions::Check() const {
  MVS2_CHECK(!workspace_path.empty(), "patch_match_stereo: --workspace_path is required");
  MVS2_CHECK(Lower(workspace_format) == "colmap",
             "patch_match_stereo: only --workspace_format COLMAP is supported, got '" << workspace_format << "'");
  MVS2_CHECK(max_image_size == -1 || max_image_size >= 16,
             "patch_match_stereo: --PatchMatchStereo.max_image_size must be -1 or at least 16, got " << max_image_size);
  MVS2_CHECK(num_depths == 0 || num_depths >= 2,
             "patch_match_stereo: --num_depths must be 0 (the checkpoint's) or at least 2, got " << num_depths);
  MVS2_CHECK(num_views >= 0, "patch_match_stereo: --num_views must be 0 (the checkpoint's) or at least 1, got "
                                 << num_views);
  MVS2_CHECK(filter_views >= -1,
             "patch_match_stereo: --filter_views must be -1 (every neighbour), 0 (the sources) or more, got "
                 << filter_views);
  MVS2_CHECK(adapt_iters >= 0, "patch_match_stereo: --adapt_iters must not be negative, got " << adapt_iters);
  MVS2_CHECK(refine_views >= 0 && refine_views <= 16,
             "patch_match_stereo: --refine_views must be in [0, 16] (0 = no refinement), got " << refine_views);
  MVS2_CHECK(refine_wide == 0 || (refine_wide >= 3 && refine_wide <= 512),
             "patch_match_stereo: --refine_wide must be 0 (off) or in [3, 512], got " << refine_wide);
  MVS2_CHECK(refine_propagation >= 0 && refine_propagation <= 16,
             "patch_match_stereo: --refine_propagation must be in [0, 16] (0 = off), got " << refine_propagation);
  MVS2_CHECK(refine_fallback_views >= 0 && refine_fallback_views <= 16,
             "patch_match_stereo: --refine_fallback_views must be in [0, 16] (0 = off), got " << refine_fallback_views);
  MVS2_CHECK(std::isfinite(refine_perturb) && refine_perturb >= 0.0 && refine_perturb <= 1.0,
             "patch_match_stereo: --refine_perturb must be in [0, 1] (an NCC; 0 = off), got " << refine_perturb);
  MVS2_CHECK(std::isfinite(refine_bilateral) && refine_bilateral >= 0.0 && refine_bilateral <= 255.0,
             "patch_match_stereo: --refine_bilateral must be in [0, 255] grey levels (0 = off), got " << refine_bilateral);
  MVS2_CHECK(num_threads == -1 || num_threads >= 1,
             "patch_match_stereo: --num_threads must be -1 (all cores) or at least 1, got " << num_threads);
  MVS2_CHECK(!memory_budget_gb || std::isfinite(*memory_budget_gb),
             "patch_match_stereo: --memory_budget_gb must be a number, got " << *memory_budget_gb);
  MVS2_CHECK(image_list.empty() || image_range.empty(),
             "patch_match_stereo: give --image_list or --image_range, not both");
  if (!image_range.empty()) ParseImageRange(image_range);
  const ColmapPatchMatchOptions& c = colmap;
  if (c.gpu_index) ParseGpuIndices(*c.gpu_index);
  if (c.depth_min || c.depth_max) {
    const double low = c.depth_min.value_or(-1.0), high = c.depth_max.value_or(-1.0);
    MVS2_CHECK((low == -1.0 && high == -1.0) || (low > 0.0 && high > low && std::isfinite(high)),
               "patch_match_stereo: --PatchMatchStereo.depth_min and --PatchMatchStereo.depth_max must both be "
               "positive with depth_min < depth_max, or both -1 (the sparse model's ranges), got "
                   << low << " and " << high);
  }
  if (c.filter_min_triangulation_angle) {
    const double angle = *c.filter_min_triangulation_angle;
    MVS2_CHECK(std::isfinite(angle) && angle >= 0.0 && angle <= 180.0,
               "patch_match_stereo: --PatchMatchStereo.filter_min_triangulation_angle must be in [0, 180] degrees, "
               "got " << angle);
  }
  MVS2_CHECK(!c.filter_min_num_consistent || *c.filter_min_num_consistent >= 0,
             "patch_match_stereo: --PatchMatchStereo.filter_min_num_consistent must not be negative, got "
                 << *c.filter_min_num_consistent);
  // COLMAP also takes 0 (nothing can pass); the network's check reads 0 as "no pixel test", so it is refused.
  MVS2_CHECK(!c.filter_geom_consistency_max_cost ||
                 (std::isfinite(*c.filter_geom_consistency_max_cost) && *c.filter_geom_consistency_max_cost > 0.0),
             "patch_match_stereo: --PatchMatchStereo.filter_geom_consistency_max_cost must be positive (pixels), got "
                 << *c.filter_geom_consistency_max_cost);
  MVS2_CHECK(!c.cache_size || (std::isfinite(*c.cache_size) && *c.cache_size > 0.0),
             "patch_match_stereo: --PatchMatchStereo.cache_size must be positive (GB), got " << *c.cache_size);
  MVS2_CHECK(!c.random_seed || *c.random_seed >= 0,
             "patch_match_stereo: --random_seed must not be negative, got " << *c.random_seed);
}

PatchMatchStereoSettings ResolvePatchMatchStereoOptions(const PatchMatchStereoOptions& options) {
  options.Check();
  const ColmapPatchMatchOptions& c = options.colmap;
  PatchMatchStereoSettings settings;
  std::vector<std::string>& warnings = settings.warnings;

  settings.device = options.device;
  if (c.gpu_index) {
    const std::vector<int> gpus = ParseGpuIndices(*c.gpu_index);
    if (gpus[0] >= 0) settings.device = "cuda:" + std::to_string(gpus[0]);
    if (gpus.size() > 1) {
      warnings.push_back("--PatchMatchStereo.gpu_index " + *c.gpu_index + ": the network runs on one device, " +
                         settings.device + (gpus[0] >= 0 ? " (the first of the list)" : " (the list starts with -1)"));
    }
  }

  if (options.memory_budget_gb) {
    settings.memory_budget_gb = *options.memory_budget_gb;
    if (c.cache_size) {
      warnings.push_back("--PatchMatchStereo.cache_size " + FormatNumber(*c.cache_size) + " ignored: --memory_budget_gb " +
                         FormatNumber(*options.memory_budget_gb) + " is given and wins");
    }
  } else if (c.cache_size) {
    settings.memory_budget_gb = *c.cache_size;
  }

  if (c.depth_min.value_or(-1.0) > 0.0) {
    settings.depth_min = *c.depth_min;
    settings.depth_max = *c.depth_max;
  }

  // The geometric filter. filter = false keeps every pixel with depth (and so writes the photometric depth);
  // the per-source checks still run, and shape the consistency graph.
  if (c.filter_min_num_consistent) settings.consistency.min_consistent_views = *c.filter_min_num_consistent;
  if (c.filter && !*c.filter) settings.consistency.min_consistent_views = 0;
  if (c.filter_min_triangulation_angle) {
    settings.consistency.min_triangulation_angle_deg = *c.filter_min_triangulation_angle;
  }
  if (c.filter_geom_consistency_max_cost) settings.consistency.pixel_tau = *c.filter_geom_consistency_max_cost;
  if (!options.geom_consistency) {
    // COLMAP filters its photometric maps with these when geom_consistency is off; the network's are never
    // filtered, and there is no geometric pass to apply them to.
    const auto unused = [&](const char* name) {
      warnings.push_back(std::string("--PatchMatchStereo.") + name +
                         " applies to the geometric pass, which --PatchMatchStereo.geom_consistency false turns "
                         "off: ignored (the photometric maps are not filtered)");
    };
    if (c.filter.value_or(false)) unused("filter");
    if (c.filter_min_triangulation_angle) unused("filter_min_triangulation_angle");
    if (c.filter_min_num_consistent) unused("filter_min_num_consistent");
    if (c.filter_geom_consistency_max_cost) unused("filter_geom_consistency_max_cost");
    if (c.write_consistency_graph) {
      warnings.push_back("--PatchMatchStereo.write_consistency_graph needs the geometric pass "
                         "(--PatchMatchStereo.geom_consistency true): no consistency graph is written");
    }
  }
  settings.consistency.Check();

  if (c.random_seed) settings.adapt_seed = static_cast<uint64_t>(*c.random_seed);
  if (c.pmvs_option_name) {
    warnings.push_back("--pmvs_option_name " + *c.pmvs_option_name +
                       " applies to --workspace_format PMVS only (not supported), ignored");
  }
  for (const std::string& name : c.ignored) {
    warnings.push_back("--" + name + " does not apply to the network (COLMAP's patch-match parameter), ignored");
  }
  return settings;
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

// Where COLMAP writes the consistency graph of the geometric pass.
std::string ConsistencyGraphPath(const std::string& workspace, const std::string& name) {
  return (fs::path(workspace) / "stereo" / "consistency_graphs" / (name + ".geometric.bin")).string();
}

std::vector<std::string> GeometricMapPaths(const std::string& ws, const std::string& name, bool with_graph) {
  std::vector<std::string> paths = {colmap::MapPath(ws, name, colmap::MapKind::kDepth, "geometric"),
                                    colmap::MapPath(ws, name, colmap::MapKind::kNormal, "geometric"),
                                    OcclusionPath(ws, name)};
  if (with_graph) paths.push_back(ConsistencyGraphPath(ws, name));
  return paths;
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

// A mask at the map's size: nearest neighbour, so it stays 0 / non-zero.
Mask LoadMask(const std::string& path, const Camera& camera) {
  Mask mask = colmap::ReadMask(path);
  if (mask.width() == camera.width() && mask.height() == camera.height()) return mask;
  Mask resized(camera.width(), camera.height());
  const cv::Mat src(mask.height(), mask.width(), CV_8UC1, mask.data().data());
  cv::Mat dst(resized.height(), resized.width(), CV_8UC1, resized.data().data());
  cv::resize(src, dst, dst.size(), 0, 0, cv::INTER_NEAREST);
  return resized;
}

// The views of `views` that `keep` marks, their neighbour lists renumbered (dropped neighbours left out);
// kept[k] is the index in `views` of new view k.
ViewSet KeepViews(const ViewSet& views, const std::vector<bool>& keep, std::vector<int>* kept) {
  std::vector<int> new_index(views.size(), -1);
  kept->clear();
  for (size_t v = 0; v < views.size(); ++v) {
    if (!keep[v]) continue;
    new_index[v] = static_cast<int>(kept->size());
    kept->push_back(static_cast<int>(v));
  }
  std::vector<View> out;
  for (const int v : *kept) {
    View view = views[v];
    view.neighbors.clear();
    for (const int n : views[v].neighbors)
      if (new_index[n] >= 0) view.neighbors.push_back(new_index[n]);
    out.push_back(std::move(view));
  }
  return ViewSet(std::move(out));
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
                         const PatchMatchStereoOptions& options, const PatchMatchStereoSettings& resolved,
                         bool chunked, double* seconds, std::ostream* log) {
  const fs::path adapted = fs::path(ws) / "stereo" / "mvs2_adapted.pt";
  const fs::path record = fs::path(ws) / "stereo" / "mvs2_adapted.txt";
  network::AdaptationOptions adapt;
  adapt.iterations = options.adapt_iters;
  adapt.device = resolved.device;
  adapt.num_threads = options.num_threads;
  if (resolved.adapt_seed) adapt.seed = *resolved.adapt_seed;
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
  // Concurrent chunks would each adapt and overwrite one another's checkpoint: a chunk only reuses one.
  MVS2_CHECK(!chunked, adapted.string() << ": no adapted weights from these settings, and a chunk (--image_list, "
                                           "--image_range) does not adapt (concurrent chunks would each adapt): run "
                                           "--adapt_iters " << options.adapt_iters
                                        << " once on the whole workspace first, or the chunks without it");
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

// Grey images of the workspace at their views' sizes for the photometric refinement, the last `capacity` kept
// (a reference and its neighbours are mostly the previous reference's too). The images the network decodes are
// put here as it reads them, so that the refinement decodes only those the network took from its feature cache.
class GreyCache {
 public:
  GreyCache(std::string workspace, size_t capacity) : workspace_(std::move(workspace)), capacity_(capacity) {}
  void Put(int v, const RgbImage& image) {
    for (auto it = entries_.begin(); it != entries_.end(); ++it) {
      if (it->first != v) continue;
      entries_.erase(it);
      break;
    }
    entries_.emplace_front(v, network::GreyFromRgb(image.data().data(), image.width(), image.height()));
    while (entries_.size() > capacity_) entries_.pop_back();
  }
  const std::vector<float>& Get(const ViewSet& views, int v) {
    for (auto it = entries_.begin(); it != entries_.end(); ++it) {
      if (it->first != v) continue;
      entries_.splice(entries_.begin(), entries_, it);
      return entries_.front().second;
    }
    Put(v, LoadImage((fs::path(workspace_) / "images" / views[v].name).string(), views[v].camera));
    return entries_.front().second;
  }

 private:
  std::string workspace_;
  size_t capacity_;
  std::list<std::pair<int, std::vector<float>>> entries_;
};

// The network's depth of reference v refined photometrically against its first refine_views neighbours.
DepthMap RefineAgainstNeighbours(const ViewSet& views, int v, const DepthMap& depth,
                                 const PatchMatchStereoOptions& options, GreyCache* cache,
                                 network::DepthRefinementStats* stats) {
  network::RefinementView reference{views[v].camera, views[v].pose, cache->Get(views, v), views[v].depth_min,
                                    views[v].depth_max};
  const std::vector<int>& neighbors = views[v].neighbors;
  auto sources_in = [&](size_t begin, size_t end) {
    std::vector<network::RefinementView> sources;
    for (size_t k = begin; k < std::min(end, neighbors.size()); ++k) {
      const int s = neighbors[k];
      sources.push_back(network::RefinementView{views[s].camera, views[s].pose, cache->Get(views, s), 0.0, 0.0});
    }
    return sources;
  };
  network::DepthRefinementOptions refine;
  refine.num_threads = options.num_threads;
  refine.wide_hypotheses = options.refine_wide;
  refine.propagation_iterations = options.refine_propagation;
  refine.polish = options.refine_polish;
  refine.bilateral_sigma_color = options.refine_bilateral;
  refine.perturb_below = options.refine_perturb;
  const size_t first = static_cast<size_t>(options.refine_views);
  const bool fallback = options.refine_fallback_views > 0 && neighbors.size() > first;
  DepthMap scores;
  DepthMap refined =
      network::RefineDepth(reference, depth, sources_in(0, first), refine, stats, nullptr, fallback ? &scores : nullptr);
  if (!fallback) return refined;
  // The pixels the first sources left unconfirmed: textured (scored), below the bar or seen by none of them.
  Mask unconfirmed(depth.width(), depth.height(), 0);
  size_t count = 0;
  for (int r = 0; r < depth.height(); ++r) {
    for (int c = 0; c < depth.width(); ++c) {
      const float score = scores.at(r, c);
      if (!std::isnan(score) && score < kRefineFallbackBelow) {
        unconfirmed.at(r, c) = 1;
        ++count;
      }
    }
  }
  if (count == 0) return refined;
  network::DepthRefinementStats second;
  refined = network::RefineDepth(reference, refined, sources_in(first, first + options.refine_fallback_views),
                                 refine, &second, &unconfirmed);
  if (stats != nullptr) {
    stats->refined += second.refined;
    stats->wide += second.wide;
    stats->propagated += second.propagated;
    stats->polished += second.polished;
    stats->perturbed += second.perturbed;
    stats->fallback += second.pixels;
    stats->seconds += second.seconds;
  }
  return refined;
}

double PeakRssGb() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return usage.ru_maxrss / (1024.0 * 1024.0);  // KiB on Linux
}

// stereo/mvs2_records/NAME.txt: the keys of the inputs that made a reference's maps ("raw=..." for the
// photometric maps, "geometric=..." for the geometric ones), written after the maps. A rerun keeps maps only
// under the same keys, so maps made with other weights, planes, sources, cameras, depth ranges, images, masks or
// filter settings (or by another program) are recomputed.
std::string RecordPath(const std::string& ws, const std::string& name) {
  return (fs::path(ws) / "stereo" / "mvs2_records" / (name + ".txt")).string();
}

struct MapRecord {
  std::string raw, geometric;
};

MapRecord ReadMapRecord(const std::string& path) {
  MapRecord record;
  if (!fs::is_regular_file(path)) return record;
  std::istringstream lines(ReadFile(path));
  std::string line;
  while (std::getline(lines, line)) {
    if (line.rfind("raw=", 0) == 0) record.raw = line.substr(4);
    if (line.rfind("geometric=", 0) == 0) record.geometric = line.substr(10);
  }
  return record;
}

void WriteMapRecord(const std::string& path, const MapRecord& record) {
  CreateDirectories(fs::path(path).parent_path().string());
  WriteTextFileAtomic(path, "raw=" + record.raw + "\ngeometric=" + record.geometric + "\n");
}

std::string FileHash(const std::string& path) {
  return fs::is_regular_file(path) ? HexDigest(Fnv1a64(ReadFile(path))) : "none";
}

// What a reference's photometric maps depend on.
std::string RawKey(const View& view, const std::vector<std::string>& source_names, const std::string& network_key,
                   const std::string& image_hash, const std::string& mask_hash) {
  std::ostringstream key;
  key << network_key << "|camera " << view.camera.ToString() << "|pose " << FormatExact(view.pose.q[0]) << " "
      << FormatExact(view.pose.q[1]) << " " << FormatExact(view.pose.q[2]) << " " << FormatExact(view.pose.q[3])
      << " " << FormatExact(view.pose.t[0]) << " " << FormatExact(view.pose.t[1]) << " " << FormatExact(view.pose.t[2])
      << "|range " << FormatExact(view.depth_min) << " " << FormatExact(view.depth_max) << "|sources "
      << JoinStrings(source_names, ",") << "|image " << image_hash << "|mask " << mask_hash;
  return HexDigest(Fnv1a64(key.str()));
}

// The workspace's views (in the sparse model's file order) with their depth ranges and the neighbours of the view
// selection, which `selection` describes. The model is read without its images' 2D points (most of its bytes:
// the view selection and the depth ranges need the tracks only), used and freed here, before the network
// allocates anything: the process's heap is never trimmed (core/startup.h), so what the model took is what the
// network reuses, and a chunk's peak memory does not grow with the whole scene's observations.
ViewSet LoadWorkspaceViews(const std::string& ws, const ColmapPatchMatchOptions& colmap_options, std::ostream* log,
                           colmap::WorkspaceViewSelection* selection) {
  colmap::SparseModelReadOptions read;
  read.points2D = false;
  const colmap::Reconstruction model = colmap::ReadSparseModel((fs::path(ws) / "sparse").string(), read);
  if (colmap_options.config_path.empty()) {
    // With the model read above: the view selection does not read (and hold) a second copy.
    *selection = colmap::SelectWorkspaceViews(model, ws, colmap::ViewSelectionOptions());
  } else {
    // COLMAP reads --config_path instead of the workspace's file, as it is: so do we, and never write it.
    selection->config_path = colmap_options.config_path;
    MVS2_CHECK(fs::is_regular_file(selection->config_path),
               selection->config_path << ": the --config_path file does not exist");
    selection->neighbors = colmap::NeighborsFromPatchMatchConfig(
        model, colmap::ReadPatchMatchConfig(selection->config_path), colmap::ViewSelectionOptions(),
        selection->config_path);
    selection->from_user_config = true;
  }
  return colmap::MakeViewSet(model, selection->neighbors, colmap::DepthRangeOptions(), log);
}

}  // namespace

PatchMatchStereoSummary RunPatchMatchStereo(const PatchMatchStereoOptions& options) {
  const PatchMatchStereoSettings settings = ResolvePatchMatchStereoOptions(options);
  const ColmapPatchMatchOptions& colmap_options = options.colmap;
  const auto start = std::chrono::steady_clock::now();
  PatchMatchStereoSummary summary;
  const auto warn = [&](const std::string& line) {
    summary.warnings.push_back(line);
    std::cout << "patch_match_stereo: warning: " << line << std::endl;
  };
  for (const std::string& line : settings.warnings) warn(line);

  const std::string& ws = options.workspace_path;
  MVS2_CHECK(fs::is_directory(ws), ws << ": the workspace folder does not exist");
  MVS2_CHECK(fs::is_directory(fs::path(ws) / "images"),
             ws << ": not a COLMAP dense workspace (no images/ folder; run colmap image_undistorter first)");
  const std::string weights = options.weights.empty() ? network::DefaultWeightsPath() : options.weights;
  MVS2_CHECK(fs::is_regular_file(weights), weights << ": the network weights file does not exist");
  std::ostream* log = options.verbose ? &std::cout : nullptr;

  colmap::WorkspaceViewSelection selection;
  ViewSet all_views = LoadWorkspaceViews(ws, colmap_options, log, &selection);
  if (settings.depth_min > 0.0) {
    for (size_t v = 0; v < all_views.size(); ++v) {
      all_views[v].depth_min = settings.depth_min;
      all_views[v].depth_max = settings.depth_max;
    }
  }
  if (options.max_image_size > 0) {
    for (size_t v = 0; v < all_views.size(); ++v) {
      all_views[v].camera = all_views[v].camera.scaled_to_max_size(options.max_image_size);
    }
  }

  // Images whose file is missing. One that is a reference or a source is an error, unless allowed: then it is
  // dropped, as a reference and as a source. Those no reference uses are dropped either way (COLMAP never
  // reads them), so that adaptation, which reads every image, does not trip over them.
  std::vector<bool> used(all_views.size(), false), keep(all_views.size(), true);
  for (size_t v = 0; v < all_views.size(); ++v) {
    if (all_views[v].neighbors.empty()) continue;
    used[v] = true;
    for (const int n : all_views[v].neighbors) used[n] = true;
  }
  for (size_t v = 0; v < all_views.size(); ++v) {
    const std::string path = (fs::path(ws) / "images" / all_views[v].name).string();
    if (fs::is_regular_file(path)) continue;
    keep[v] = false;
    if (!used[v]) {
      if (log != nullptr) *log << "patch_match_stereo: " << path << " is missing; no reference uses it" << std::endl;
      continue;
    }
    MVS2_CHECK(colmap_options.allow_missing_files,
               path << ": image file missing (the sparse model lists '" << all_views[v].name
                    << "'; --PatchMatchStereo.allow_missing_files 1 skips such images)");
    summary.skipped.push_back(all_views[v].name + ": image file " + path +
                              " is missing (--PatchMatchStereo.allow_missing_files)");
  }
  // model_index[v]: the image's index in the sparse model (file order), as COLMAP numbers images.
  std::vector<int> model_index;
  ViewSet views = KeepViews(all_views, keep, &model_index);

  std::vector<int> references;
  for (size_t v = 0; v < views.size(); ++v) {
    if (views[v].neighbors.empty()) {
      if (!all_views[model_index[v]].neighbors.empty()) {
        summary.skipped.push_back(views[v].name + ": no neighbour view with an image file left");
      } else {
        summary.skipped.push_back(views[v].name + ": no neighbour view in " + selection.config_path);
      }
      continue;
    }
    references.push_back(static_cast<int>(v));
  }
  for (const std::string& s : summary.skipped) std::cout << "patch_match_stereo: skipped " << s << std::endl;
  MVS2_CHECK(!references.empty(), ws << ": no image has a neighbour view to match against");
  // fusion.cfg lists every reference of the workspace, whichever chunk this run computes.
  std::vector<std::string> all_reference_names;
  std::vector<bool> is_reference(views.size(), false);
  for (const int v : references) {
    all_reference_names.push_back(views[v].name);
    is_reference[v] = true;
  }
  summary.num_workspace_references = static_cast<int>(references.size());

  // A chunk: only its references are computed (their sources are read, never written).
  const bool chunked = !options.image_list.empty() || !options.image_range.empty();
  std::vector<bool> in_chunk(views.size(), !chunked);
  if (chunked) {
    std::vector<int> chunk;
    if (!options.image_range.empty()) {
      const auto [first, last] = ParseImageRange(options.image_range);
      if (first >= static_cast<int>(references.size())) {
        // The last chunks of a job array sized before SfM knew how many images it would register.
        std::cout << "patch_match_stereo: --image_range " << options.image_range << " starts past the last of the "
                  << references.size() << " references of " << ws << ": nothing to compute" << std::endl;
        summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
        summary.peak_memory_gb = PeakRssGb();
        return summary;
      }
      chunk.assign(references.begin() + first,
                   references.begin() + std::min(last, static_cast<int>(references.size())));
    } else {
      MVS2_CHECK(fs::is_regular_file(options.image_list), options.image_list << ": the --image_list file does not exist");
      std::istringstream lines(ReadFile(options.image_list));
      std::string line;
      int line_number = 0;
      std::vector<bool> listed(views.size(), false);
      // The sparse model's image names: all_views is in its file order.
      std::unordered_map<std::string, int> model_image_of;
      for (size_t i = 0; i < all_views.size(); ++i) model_image_of.emplace(all_views[i].name, static_cast<int>(i));
      while (std::getline(lines, line)) {
        ++line_number;
        line.erase(line.find_last_not_of(" \t\r") + 1);
        line.erase(0, line.find_first_not_of(" \t"));
        if (line.empty() || line[0] == '#') continue;
        const auto found = model_image_of.find(line);
        const int model_image = found == model_image_of.end() ? -1 : found->second;
        MVS2_CHECK(model_image >= 0, options.image_list << ":" << line_number << ": image '" << line
                                                        << "' is not in the sparse model of " << ws);
        const auto it = std::find(model_index.begin(), model_index.end(), model_image);
        const int v = it == model_index.end() ? -1 : static_cast<int>(it - model_index.begin());
        if (v < 0 || std::find(references.begin(), references.end(), v) == references.end()) {
          std::cout << "patch_match_stereo: " << options.image_list << ":" << line_number << ": '" << line
                    << "' is skipped (above), nothing to compute for it" << std::endl;
          continue;
        }
        listed[v] = true;
      }
      for (const int v : references)
        if (listed[v]) chunk.push_back(v);
      MVS2_CHECK(!chunk.empty(), options.image_list << ": lists no reference image of " << ws);
    }
    for (const int v : chunk) in_chunk[v] = true;
    if (log != nullptr) {
      *log << "patch_match_stereo: chunk of " << chunk.size() << " of the " << references.size() << " references ("
           << views[chunk.front()].name << " ... " << views[chunk.back()].name << ")" << std::endl;
    }
    references = chunk;
  }
  // Images whose keys are needed: the references computed, and their sources that are references themselves
  // (the geometric key of a reference holds its sources' photometric keys).
  std::vector<int> keyed = references;
  {
    std::vector<bool> seen(views.size(), false);
    for (const int v : references) seen[v] = true;
    for (const int v : references) {
      for (const int n : views[v].neighbors) {
        if (seen[n] || !is_reference[n]) continue;
        seen[n] = true;
        keyed.push_back(n);
      }
    }
  }

  const bool write_graph = colmap_options.write_consistency_graph && options.geom_consistency;

  // Masks, checked before the network starts (of the chunk's sources too: their keys hold their masks).
  std::vector<std::string> mask_paths(views.size());
  if (!options.mask_path.empty()) {
    MVS2_CHECK(fs::is_directory(options.mask_path), options.mask_path << ": the --mask_path folder does not exist");
    for (const int v : keyed) {
      const std::string path = (fs::path(options.mask_path) / (views[v].name + ".png")).string();
      if (fs::is_regular_file(path)) {
        mask_paths[v] = path;
        continue;
      }
      MVS2_CHECK(colmap_options.allow_missing_files,
                 path << ": mask file missing for image '" << views[v].name
                      << "' (--mask_path; --PatchMatchStereo.allow_missing_files 1 leaves such images unmasked)");
      if (in_chunk[v]) {
        warn(views[v].name + ": no mask " + path + ", left unmasked (--PatchMatchStereo.allow_missing_files)");
      }
    }
  }

  // The keys of every reference's inputs (stereo/mvs2_records): maps are kept only where they match.
  std::ostringstream network_key;
  network_key << "weights " << HexDigest(Fnv1a64(ReadFile(weights))) << "|planes " << options.num_depths << "|views "
              << options.num_views << "|adapt " << options.adapt_iters << " seed "
              << (settings.adapt_seed ? std::to_string(*settings.adapt_seed) : "default");
  if (options.refine_views > 0) {
    // Only when on, so that maps made before the refinement existed keep their keys.
    network::DepthRefinementOptions r;
    r.wide_hypotheses = options.refine_wide;
    network_key << "|refine " << options.refine_views << " wide " << r.wide_hypotheses << " "
                << FormatExact(r.wide_min_ncc) << " " << r.window_radius << " " << r.window_step << " "
                << r.num_hypotheses << " " << FormatExact(r.relative_step) << " " << FormatExact(r.min_ncc) << " "
                << FormatExact(r.min_window_std);
    // The searches' texture bar changed what the wide search does: only keyed when there is a search, so that
    // maps refined locally only keep their keys.
    if (r.wide_hypotheses > 0 || options.refine_propagation > 0) {
      network_key << " search_std " << FormatExact(r.search_min_window_std);
    }
    // The single-source wide search and the propagation's better-half score came later: keyed only where they
    // act, so that maps refined without them keep their keys.
    if (r.wide_hypotheses > 0) network_key << " wide_single " << FormatExact(r.wide_single_min_ncc);
    // Only when on, so that maps made before the propagation existed keep their keys.
    if (options.refine_propagation > 0) {
      network_key << " propagation " << options.refine_propagation << " better_half";
    }
    if (options.refine_polish && options.refine_propagation > 0) network_key << " polish";
    if (options.refine_bilateral > 0.0) network_key << " bilateral " << FormatExact(options.refine_bilateral);
    if (options.refine_perturb > 0.0 && options.refine_propagation > 0) {
      network_key << " perturb " << FormatExact(options.refine_perturb);
    }
    if (options.refine_fallback_views > 0) {
      network_key << " fallback " << options.refine_fallback_views << " below " << FormatExact(kRefineFallbackBelow);
    }
  }
  std::vector<std::string> raw_keys(views.size());
  for (const int v : keyed) {
    std::vector<std::string> sources;
    for (const int n : views[v].neighbors) sources.push_back(views[n].name);
    raw_keys[v] = RawKey(views[v], sources, network_key.str(),
                         FileHash((fs::path(ws) / "images" / views[v].name).string()),
                         mask_paths[v].empty() ? "none" : FileHash(mask_paths[v]));
  }
  std::ostringstream filter_key;
  const network::ConsistencyOptions& c = settings.consistency;
  filter_key << FormatExact(c.depth_tau) << " " << FormatExact(c.pixel_tau) << " " << c.bilinear << " "
             << c.min_consistent_views << " " << FormatExact(c.min_triangulation_angle_deg) << " graph " << write_graph;
  // Only when set, so that maps filtered against the sources alone keep their keys.
  if (options.filter_views != 0) filter_key << " against " << options.filter_views;
  std::vector<std::string> geometric_keys(views.size());
  for (const int v : references) {
    std::string key = filter_key.str() + "|" + raw_keys[v];
    for (const int n : views[v].neighbors) key += "|" + (raw_keys[n].empty() ? std::string("source") : raw_keys[n]);
    geometric_keys[v] = HexDigest(Fnv1a64(key));
  }

  std::vector<int> raw_todo, geometric_todo;
  int stale = 0;
  std::vector<MapRecord> records(views.size());
  for (const int v : references) {
    const std::string& name = views[v].name;
    records[v] = ReadMapRecord(RecordPath(ws, name));
    const bool raw_exist = AllExist(RawMapPaths(ws, name));
    const bool raw_done = !options.overwrite && raw_exist && records[v].raw == raw_keys[v];
    const bool geometric_exist = AllExist(GeometricMapPaths(ws, name, write_graph));
    const bool geometric_done = !options.geom_consistency ||
                                (raw_done && geometric_exist && records[v].geometric == geometric_keys[v]);
    if (!options.overwrite && ((raw_exist && !raw_done) || (raw_done && geometric_exist && !geometric_done))) ++stale;
    if (!raw_done) raw_todo.push_back(v);
    if (!geometric_done) geometric_todo.push_back(v);
    if (raw_done && geometric_done) ++summary.num_resumed;
  }
  summary.num_images = static_cast<int>(references.size());
  summary.num_stale = stale;
  if (chunked && !geometric_todo.empty()) {
    // The geometric pass reads the sources' photometric maps; a chunk never computes those of sources outside
    // it (another chunk owns them), so they must be there already, from the same inputs.
    std::vector<std::string> missing;
    std::vector<bool> checked(views.size(), false);
    for (const int v : geometric_todo) {
      for (const int n : views[v].neighbors) {
        if (in_chunk[n] || !is_reference[n] || checked[n]) continue;
        checked[n] = true;
        const bool there = AllExist(RawMapPaths(ws, views[n].name)) &&
                           ReadMapRecord(RecordPath(ws, views[n].name)).raw == raw_keys[n];
        if (!there) missing.push_back(views[n].name);
      }
    }
    MVS2_CHECK(missing.empty(),
               ws << ": the geometric pass of this chunk needs the photometric maps of " << missing.size()
                  << " source images outside it, made from the same inputs (first: '" << missing.front()
                  << "'); run every chunk with --PatchMatchStereo.geom_consistency false first");
  }
  if (summary.num_resumed > 0 && log != nullptr) {
    *log << "patch_match_stereo: " << summary.num_resumed << " of " << references.size()
         << " images already have all their maps from the same inputs and options (resumed; --overwrite recomputes "
            "them)"
         << std::endl;
  }
  if (stale > 0 && log != nullptr) {
    *log << "patch_match_stereo: " << stale << " of " << references.size()
         << " images have maps made from other inputs or options (weights, planes, sources, cameras, depth range, "
            "image, mask or filter; or by another program): recomputing them"
         << std::endl;
  }

  for (const char* dir : {"depth_maps", "normal_maps", "confidence_maps", "occlusion_maps"}) {
    CreateDirectories((fs::path(ws) / "stereo" / dir).string());
  }
  if (write_graph) CreateDirectories((fs::path(ws) / "stereo" / "consistency_graphs").string());
  // Normals of refined maps over +-3 pixels (network::kRefinedNormalStride); the network's own smooth depth: +-1.
  const int normal_stride = options.refine_views > 0 ? network::kRefinedNormalStride : 1;
  if (!raw_todo.empty() || !geometric_todo.empty()) {
    network::SceneInferenceOptions inference_options;
    inference_options.checkpoint_path =
        options.adapt_iters > 0 && !raw_todo.empty()
            ? AdaptToScene(ws, weights, views, options, settings, chunked, &summary.adapt_seconds, log)
            : weights;
    inference_options.device = settings.device;
    inference_options.num_threads = options.num_threads;
    inference_options.num_depths = options.num_depths;
    inference_options.num_views = options.num_views;
    inference_options.filter_views = options.filter_views;
    inference_options.memory_budget_gb = settings.memory_budget_gb;
    inference_options.consistency = settings.consistency;
    inference_options.verbose = options.verbose;
    network::SceneInference inference(inference_options);

    if (!raw_todo.empty()) {
      GreyCache grey_cache(ws, 2 * (options.refine_views + options.refine_fallback_views) + 2);
      const network::ImageLoader images = [&](int v) {
        RgbImage image = LoadImage((fs::path(ws) / "images" / views[v].name).string(), views[v].camera);
        if (options.refine_views > 0) grey_cache.Put(v, image);
        return image;
      };
      network::DepthRefinementStats refinement;
      inference.PredictRaw(views, raw_todo, images, [&](int v, network::RawViewDepth&& result) {
        const std::string& name = views[v].name;
        if (!mask_paths[v].empty()) {
          // Before anything is written: masked pixels never become depth, for the geometric pass or fusion.
          const Mask mask = LoadMask(mask_paths[v], views[v].camera);
          for (size_t p = 0; p < mask.data().size(); ++p) {
            if (mask.data()[p] != 0) continue;
            result.depth.data()[p] = 0.0f;
            result.confidence.data()[p] = 0.0f;
          }
        }
        if (options.refine_views > 0) {
          network::DepthRefinementStats refined;
          result.depth = RefineAgainstNeighbours(views, v, result.depth, options, &grey_cache, &refined);
          refinement += refined;
        }
        WriteMap(colmap::MapPath(ws, name, colmap::MapKind::kDepth, "photometric"), result.depth);
        WriteMap(colmap::MapPath(ws, name, colmap::MapKind::kNormal, "photometric"),
                 NormalsFromDepth(result.depth, views[v].camera, 0.05, normal_stride, options.num_threads));
        // Written last: its presence marks the first pass of this image as complete.
        WriteMap(ConfidencePath(ws, name), result.confidence);
        records[v].raw = raw_keys[v];
        records[v].geometric.clear();
        WriteMapRecord(RecordPath(ws, name), records[v]);
      });
      if (options.refine_views > 0 && log != nullptr && refinement.pixels > 0) {
        *log << "patch_match_stereo: photometric refinement moved " << refinement.refined << " of "
             << refinement.pixels << " pixels with depth ("
             << std::fixed << std::setprecision(1) << 100.0 * refinement.refined / refinement.pixels << "%)"
             << std::defaultfloat;
        if (options.refine_wide > 0) *log << ", and " << refinement.wide << " by the wide search";
        if (options.refine_propagation > 0) {
          *log << ", then " << refinement.propagated << " to a neighbour's plane in " << options.refine_propagation
               << " propagation sweeps";
          if (options.refine_polish) *log << " (" << refinement.polished << " of them moved again by the polish)";
          if (options.refine_perturb > 0.0) *log << " and " << refinement.perturbed << " to a perturbed plane of their own";
        }
        if (options.refine_fallback_views > 0) {
          *log << "; " << refinement.fallback << " it left unconfirmed refined again against "
               << options.refine_fallback_views << " further neighbours";
        }
        *log << ", in " << Progress::FormatDuration(refinement.seconds) << std::endl;
      }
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
        if (write_graph) {
          const int w = result.depth.width(), h = result.depth.height();
          colmap::ConsistencyGraph graph(w, h);
          std::vector<int> images;
          for (int row = 0; row < h; ++row) {
            for (int col = 0; col < w; ++col) {
              images.clear();
              for (size_t k = 0; k < result.sources.size(); ++k) {
                if (result.consistent_with[k].at(row, col) != 0) images.push_back(model_index[result.sources[k]]);
              }
              if (!images.empty()) graph.Add(row, col, images);
            }
          }
          const std::string path = ConsistencyGraphPath(ws, name);
          CreateDirectories(fs::path(path).parent_path().string());
          colmap::WriteConsistencyGraph(path, graph);
        }
        WriteMap(colmap::MapPath(ws, name, colmap::MapKind::kDepth, "geometric"), result.depth);
        WriteMap(colmap::MapPath(ws, name, colmap::MapKind::kNormal, "geometric"),
                               NormalsFromDepth(result.depth, views[v].camera, 0.05, normal_stride, options.num_threads));
        WriteMap(OcclusionPath(ws, name), result.occlusion);
        records[v].raw = raw_keys[v];
        records[v].geometric = geometric_keys[v];
        WriteMapRecord(RecordPath(ws, name), records[v]);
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

  // Every chunk writes the same file (atomically), so concurrent chunks leave the whole workspace's list.
  colmap::WriteFusionConfig((fs::path(ws) / "stereo" / "fusion.cfg").string(), all_reference_names);
  summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  summary.peak_memory_gb = PeakRssGb();
  return summary;
}

}  // namespace mvs2
