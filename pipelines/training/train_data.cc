#include "pipelines/training/train_data.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <numeric>
#include <ostream>
#include <random>
#include <sstream>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "colmap_plugin/dense_io.h"
#include "colmap_plugin/depth_range.h"
#include "colmap_plugin/image_codecs.h"
#include "colmap_plugin/sparse_model.h"
#include "colmap_plugin/view_selection.h"
#include "core/error.h"
#include "core/file_io.h"

namespace fs = std::filesystem;

namespace mvs2 {
namespace train {
namespace {

constexpr double kPi = 3.14159265358979323846;

struct CachedWorkspace {
  WorkspaceSummary summary;
  ViewSet views;                 // cameras at the cached size
  std::vector<cv::Mat> images;   // CV_8UC3 RGB at the cached size
  std::vector<cv::Mat> gt;       // CV_32F at the cached size (map convention); empty when none
  std::vector<int> references;   // views with enough neighbours
};

// A generator for one purpose and one counter, independent of every other (seed, purpose, counter).
std::mt19937_64 MakeRng(uint64_t seed, uint64_t purpose, int64_t counter) {
  std::seed_seq seq{static_cast<uint32_t>(seed), static_cast<uint32_t>(seed >> 32), static_cast<uint32_t>(purpose),
                    static_cast<uint32_t>(counter), static_cast<uint32_t>(static_cast<uint64_t>(counter) >> 32)};
  return std::mt19937_64(seq);
}

double UniformIn(std::mt19937_64& rng, double lo, double hi) {
  return lo + (hi - lo) * std::uniform_real_distribution<double>(0.0, 1.0)(rng);
}

int UniformInt(std::mt19937_64& rng, int lo, int hi) { return std::uniform_int_distribution<int>(lo, hi)(rng); }

Camera CroppedCamera(const Camera& camera, int x0, int y0, int width, int height) {
  return Camera::Pinhole(width, height, camera.fx(), camera.fy(), camera.cx() - x0, camera.cy() - y0);
}

// 8-bit RGB crop to planar float [0, 1].
network::ColourMap ToColourMap(const cv::Mat& rgb) {
  network::ColourMap map(rgb.cols, rgb.rows);
  const size_t plane = static_cast<size_t>(rgb.cols) * rgb.rows;
  for (int r = 0; r < rgb.rows; ++r) {
    const cv::Vec3b* row = rgb.ptr<cv::Vec3b>(r);
    for (int c = 0; c < rgb.cols; ++c) {
      const size_t index = static_cast<size_t>(r) * rgb.cols + c;
      for (int ch = 0; ch < 3; ++ch) map.data()[ch * plane + index] = row[c][ch] / 255.0f;
    }
  }
  return map;
}

DepthMap ToDepthMap(const cv::Mat& depth) {
  DepthMap map(depth.cols, depth.rows);
  for (int r = 0; r < depth.rows; ++r) {
    const float* row = depth.ptr<float>(r);
    for (int c = 0; c < depth.cols; ++c) map.at(r, c) = row[c];
  }
  return map;
}

cv::Mat Resized(const cv::Mat& image, int width, int height, int interpolation) {
  if (image.cols == width && image.rows == height) return image;
  cv::Mat out;
  cv::resize(image, out, cv::Size(width, height), 0, 0, interpolation);
  return out;
}

int AreaOrLinear(const cv::Mat& image, int width) { return width < image.cols ? cv::INTER_AREA : cv::INTER_LINEAR; }

struct Jitter {
  double gain = 1.0, contrast = 1.0, saturation = 1.0;
};

// Gain, contrast around the image mean and saturation around each pixel's grey value, clamped to [0, 1].
void ApplyJitter(const Jitter& jitter, double view_gain, network::ColourMap* image) {
  const size_t plane = image->NumPixels();
  std::vector<float>& data = image->data();
  double mean = 0.0;
  for (float v : data) mean += v;
  mean /= static_cast<double>(data.size());
  const double gain = jitter.gain * view_gain;
  for (size_t i = 0; i < plane; ++i) {
    const double grey = (data[i] + data[plane + i] + data[2 * plane + i]) / 3.0;
    for (int ch = 0; ch < 3; ++ch) {
      double v = data[ch * plane + i];
      v = grey + jitter.saturation * (v - grey);
      v = mean + jitter.contrast * (v - mean);
      data[ch * plane + i] = static_cast<float>(std::clamp(gain * v, 0.0, 1.0));
    }
  }
}

std::string FindImageFolder(const std::string& workspace) {
  MVS2_CHECK(fs::is_directory(workspace), "train data: workspace " << workspace << " is not a folder");
  const std::string images = workspace + "/images";
  MVS2_CHECK(fs::is_directory(images), "train data: workspace " << workspace << " has no images/ folder");
  MVS2_CHECK(fs::is_directory(workspace + "/sparse"), "train data: workspace " << workspace << " has no sparse/ folder");
  return images;
}

}  // namespace

void TrainDataOptions::Check() const {
  MVS2_CHECK(max_image_size >= 32, "TrainDataOptions.max_image_size must be at least 32, got " << max_image_size);
  MVS2_CHECK(crop_width >= 32 && crop_height >= 32 && crop_width % 4 == 0 && crop_height % 4 == 0,
             "TrainDataOptions crop must be at least 32x32 and a multiple of 4, got " << crop_width << "x"
                                                                                      << crop_height);
  MVS2_CHECK(min_scale > 0.0 && max_scale >= min_scale,
             "TrainDataOptions scales must satisfy 0 < min_scale <= max_scale, got " << min_scale << ", "
                                                                                     << max_scale);
  MVS2_CHECK(num_views >= 2, "TrainDataOptions.num_views must be at least 2, got " << num_views);
  MVS2_CHECK(neighbor_pool >= num_views - 1, "TrainDataOptions.neighbor_pool must be at least num_views - 1 = "
                                                 << num_views - 1 << ", got " << neighbor_pool);
  for (double j : {brightness_jitter, contrast_jitter, saturation_jitter, view_gain_jitter}) {
    MVS2_CHECK(j >= 0.0 && j < 1.0, "TrainDataOptions colour jitters must be in [0, 1), got " << j);
  }
  MVS2_CHECK(max_view_angle_deg > 0.0 && max_view_angle_deg <= 180.0,
             "TrainDataOptions.max_view_angle_deg must be in (0, 180], got " << max_view_angle_deg);
  MVS2_CHECK(validation_max_size >= 32,
             "TrainDataOptions.validation_max_size must be at least 32, got " << validation_max_size);
}

void ReadDepthRanges(const std::string& path, ViewSet* views) {
  std::ifstream in(path);
  MVS2_CHECK(in.good(), "depth ranges " << path << " cannot be opened");
  std::vector<bool> seen(views->size(), false);
  std::string line;
  int line_number = 0;
  while (std::getline(in, line)) {
    ++line_number;
    const size_t start = line.find_first_not_of(" \t\r");
    if (start == std::string::npos || line[start] == '#') continue;
    std::istringstream fields(line);
    std::string name;
    double lo = 0.0, hi = 0.0;
    fields >> name >> lo >> hi;
    MVS2_CHECK(!fields.fail(), "depth ranges " << path << " line " << line_number << ": expected 'NAME DMIN DMAX', got '"
                                               << line << "'");
    MVS2_CHECK(std::isfinite(lo) && std::isfinite(hi) && lo > 0.0 && hi > lo,
               "depth ranges " << path << " line " << line_number << ": bad range [" << lo << ", " << hi << "] of "
                               << name);
    const int index = views->Find(name);
    MVS2_CHECK(index >= 0, "depth ranges " << path << " line " << line_number << ": image '" << name
                                           << "' is not in the sparse model");
    (*views)[index].depth_min = lo;
    (*views)[index].depth_max = hi;
    seen[index] = true;
  }
  for (size_t i = 0; i < views->size(); ++i) {
    MVS2_CHECK(seen[i], "depth ranges " << path << " has no range for image '" << (*views)[i].name << "'");
  }
}

std::vector<std::vector<int>> GeometricNeighbors(const ViewSet& views, double max_view_angle_deg, int max_neighbors) {
  const colmap::ViewSelectionOptions score_options;
  const double cos_max = std::cos(max_view_angle_deg * kPi / 180.0);
  std::vector<std::vector<int>> neighbors(views.size());
  for (size_t i = 0; i < views.size(); ++i) {
    const View& ref = views[i];
    MVS2_CHECK(ref.HasDepthRange(), "geometric neighbours: view '" << ref.name << "' has no depth range");
    const Eigen::Vector3d ci = ref.pose.center();
    const Eigen::Vector3d di = ref.pose.viewing_direction();
    const Eigen::Vector3d X = ci + 0.5 * (ref.depth_min + ref.depth_max) * di;
    std::vector<std::pair<double, int>> scored;
    for (size_t j = 0; j < views.size(); ++j) {
      if (j == i) continue;
      const View& src = views[j];
      if (di.dot(src.pose.viewing_direction()) < cos_max) continue;
      const Eigen::Vector3d x = src.pose.apply(X);
      if (x.z() <= 0.0 || !src.camera.InImage(src.camera.project(x))) continue;
      const Eigen::Vector3d cj = src.pose.center();
      const double cos_angle = (ci - X).normalized().dot((cj - X).normalized());
      const double angle = std::acos(std::clamp(cos_angle, -1.0, 1.0)) * 180.0 / kPi;
      // The score alone underflows to 0 far from the prior; the angle breaks those ties (closer to the prior).
      const double score = colmap::TriangulationAngleScore(angle, score_options);
      scored.emplace_back(score - 1e-9 * std::abs(angle - score_options.angle_prior_deg), static_cast<int>(j));
    }
    std::stable_sort(scored.begin(), scored.end(), [](const auto& a, const auto& b) { return a.first > b.first; });
    for (size_t k = 0; k < scored.size() && static_cast<int>(k) < max_neighbors; ++k) {
      neighbors[i].push_back(scored[k].second);
    }
  }
  return neighbors;
}

struct TrainData::Impl {
  TrainDataOptions options;
  std::vector<CachedWorkspace> workspaces;
  std::vector<WorkspaceSummary> summaries;
  std::vector<std::pair<int, int>> references;  // (workspace, view)

  void Load(const std::string& path, std::ostream* log);
};

void TrainData::Impl::Load(const std::string& path, std::ostream* log) {
  const std::string image_folder = FindImageFolder(path);
  const colmap::Reconstruction model = colmap::ReadSparseModel(path + "/sparse");
  MVS2_CHECK(!model.images.empty(), "train data: workspace " << path << ": the sparse model has no images");
  CachedWorkspace ws;
  ws.summary.path = path;
  ws.summary.num_points = static_cast<int>(model.points3D.size());
  ws.views = colmap::ToViewSet(model);

  const std::string ranges_path = path + "/depth_ranges.txt";
  if (fs::exists(ranges_path)) {
    ReadDepthRanges(ranges_path, &ws.views);
    ws.summary.depth_range_source = "depth_ranges.txt";
  } else {
    MVS2_CHECK(!model.points3D.empty(), "train data: workspace " << path
                                                                 << " has neither sparse points nor a depth_ranges.txt: "
                                                                    "no depth range for the plane sweep");
    colmap::SetDepthRanges(model, colmap::DepthRangeOptions(), &ws.views, log);
    ws.summary.depth_range_source = "sparse points";
  }

  const int needed = options.num_views - 1;
  const int keep = std::max(options.neighbor_pool, 10);
  std::vector<std::vector<int>> neighbors(ws.views.size());
  int from_points = 0, from_geometry = 0;
  if (!model.points3D.empty()) {
    neighbors = colmap::NeighborIndices(colmap::SelectViews(model, colmap::ViewSelectionOptions()));
  }
  std::vector<std::vector<int>> geometric;
  for (size_t i = 0; i < ws.views.size(); ++i) {
    if (static_cast<int>(neighbors[i].size()) >= needed) {
      ++from_points;
      continue;
    }
    if (geometric.empty()) geometric = GeometricNeighbors(ws.views, options.max_view_angle_deg, keep);
    for (int j : geometric[i]) {
      if (static_cast<int>(neighbors[i].size()) >= keep) break;
      if (std::find(neighbors[i].begin(), neighbors[i].end(), j) == neighbors[i].end()) neighbors[i].push_back(j);
    }
    ++from_geometry;
  }
  ws.summary.neighbor_source = from_geometry == 0   ? "sparse points"
                               : from_points == 0 ? "camera geometry"
                                                  : "sparse points (" + std::to_string(from_geometry) +
                                                        " views from camera geometry)";

  ws.summary.has_ground_truth = options.load_ground_truth && fs::is_directory(path + "/gt/depth");
  for (size_t i = 0; i < ws.views.size(); ++i) {
    View& view = ws.views[i];
    view.neighbors = neighbors[i];
    MVS2_CHECK(view.camera.IsPinholeFamily(), "train data: workspace " << path << ": image '" << view.name
                                                                       << "' has camera " << view.camera.ToString()
                                                                       << "; training needs undistorted pinhole images");
    const std::string image_path = image_folder + "/" + view.name;
    MVS2_CHECK(fs::is_regular_file(image_path), "train data: image " << image_path << " is missing");
    // The header is bounded by the file's bytes first (image_codecs.h): OpenCV would allocate whatever a
    // corrupt header says, and its errors do not name the file.
    const std::string bytes = ReadFile(image_path);
    colmap::ProbeImage(image_path, bytes);
    MVS2_CHECK(bytes.size() < (1u << 31), "train data: image " << image_path << " is larger than OpenCV decodes ("
                                                                 << bytes.size() << " bytes)");
    const cv::Mat buffer(1, static_cast<int>(bytes.size()), CV_8U, const_cast<char*>(bytes.data()));
    cv::Mat bgr = cv::imdecode(buffer, cv::IMREAD_COLOR);  // as cv::imread did
    MVS2_CHECK(!bgr.empty(), "train data: image " << image_path << " cannot be decoded");
    MVS2_CHECK(bgr.cols == view.camera.width() && bgr.rows == view.camera.height(),
               "train data: image " << image_path << " is " << bgr.cols << "x" << bgr.rows << ", its camera "
                                    << view.camera.ToString());
    const Camera scaled = view.camera.scaled_to_max_size(options.max_image_size);
    cv::Mat rgb;
    cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
    ws.images.push_back(Resized(rgb, scaled.width(), scaled.height(), cv::INTER_AREA));
    if (ws.summary.has_ground_truth) {
      const std::string gt_path = path + "/gt/depth/" + view.name + ".bin";
      const DepthMap gt = colmap::ReadDepthMap(gt_path);
      MVS2_CHECK(gt.width() == view.camera.width() && gt.height() == view.camera.height(),
                 "train data: ground truth " << gt_path << " is " << gt.width() << "x" << gt.height()
                                             << ", its camera " << view.camera.ToString());
      cv::Mat depth(gt.height(), gt.width(), CV_32F, const_cast<float*>(gt.data().data()));
      ws.gt.push_back(Resized(depth, scaled.width(), scaled.height(), cv::INTER_NEAREST).clone());
    }
    view.camera = scaled;
    if (static_cast<int>(view.neighbors.size()) >= needed) {
      ws.references.push_back(static_cast<int>(i));
    } else if (log) {
      *log << "train data: " << path << ": image '" << view.name << "' has " << view.neighbors.size()
           << " neighbours (needs " << needed << "): used only as a source" << std::endl;
    }
  }
  ws.summary.num_views = static_cast<int>(ws.views.size());
  ws.summary.num_references = static_cast<int>(ws.references.size());
  ws.summary.image_width = ws.images[0].cols;
  ws.summary.image_height = ws.images[0].rows;
  MVS2_CHECK(!ws.references.empty(), "train data: workspace " << path << ": no image has " << needed
                                                              << " neighbours, so none can be a reference view");
  if (log) {
    *log << "train data: " << path << ": " << ws.summary.num_views << " views (" << ws.summary.num_references
         << " references), cached at " << ws.summary.image_width << "x" << ws.summary.image_height << ", "
         << ws.summary.num_points << " sparse points, depth ranges from " << ws.summary.depth_range_source
         << ", neighbours from " << ws.summary.neighbor_source
         << (ws.summary.has_ground_truth ? ", ground truth" : "") << std::endl;
  }
  const int index = static_cast<int>(workspaces.size());
  for (int r : ws.references) references.emplace_back(index, r);
  summaries.push_back(ws.summary);
  workspaces.push_back(std::move(ws));
}

TrainData::TrainData(const std::vector<std::string>& workspaces, const TrainDataOptions& options, std::ostream* log)
    : impl_(new Impl) {
  options.Check();
  impl_->options = options;
  MVS2_CHECK(!workspaces.empty(), "train data: no workspace given");
  for (const std::string& path : workspaces) impl_->Load(path, log);
}

TrainData::~TrainData() = default;

const TrainDataOptions& TrainData::options() const { return impl_->options; }
const std::vector<WorkspaceSummary>& TrainData::workspaces() const { return impl_->summaries; }
int64_t TrainData::num_references() const { return static_cast<int64_t>(impl_->references.size()); }
const ViewSet& TrainData::views(int workspace) const { return impl_->workspaces.at(workspace).views; }

network::TrainingGroup TrainData::Sample(int64_t iteration) const {
  MVS2_CHECK(iteration >= 0, "train data: negative iteration " << iteration);
  const TrainDataOptions& o = impl_->options;
  const int64_t count = num_references();
  const int64_t epoch = iteration / count;
  std::vector<int64_t> order(count);
  std::iota(order.begin(), order.end(), 0);
  std::mt19937_64 shuffle_rng = MakeRng(o.seed, 1, epoch);
  std::shuffle(order.begin(), order.end(), shuffle_rng);
  const auto [ws_index, ref_index] = impl_->references[order[iteration % count]];
  const CachedWorkspace& ws = impl_->workspaces[ws_index];
  std::mt19937_64 rng = MakeRng(o.seed, 2, iteration);

  // The reference and num_views - 1 distinct sources among its best neighbours.
  const View& ref = ws.views[ref_index];
  std::vector<int> pool(ref.neighbors.begin(),
                        ref.neighbors.begin() + std::min<size_t>(ref.neighbors.size(), o.neighbor_pool));
  std::shuffle(pool.begin(), pool.end(), rng);
  std::vector<int> members{ref_index};
  members.insert(members.end(), pool.begin(), pool.begin() + (o.num_views - 1));

  // One scale for the group (the views of a scene are about equally far away), at least what holds the crop.
  double scale = UniformIn(rng, o.min_scale, o.max_scale);
  Jitter jitter;
  if (o.colour_jitter) {
    jitter.gain = UniformIn(rng, 1.0 - o.brightness_jitter, 1.0 + o.brightness_jitter);
    jitter.contrast = UniformIn(rng, 1.0 - o.contrast_jitter, 1.0 + o.contrast_jitter);
    jitter.saturation = UniformIn(rng, 1.0 - o.saturation_jitter, 1.0 + o.saturation_jitter);
  }
  network::TrainingGroup group;
  Eigen::Vector3d centre_point = Eigen::Vector3d::Zero();
  for (size_t k = 0; k < members.size(); ++k) {
    const View& view = ws.views[members[k]];
    const cv::Mat& image = ws.images[members[k]];
    const double s = std::max({scale, (o.crop_width + 0.5) / image.cols, (o.crop_height + 0.5) / image.rows});
    const int sw = std::max(o.crop_width, static_cast<int>(std::lround(image.cols * s)));
    const int sh = std::max(o.crop_height, static_cast<int>(std::lround(image.rows * s)));
    const Camera scaled = view.camera.scaled(sw, sh);
    int x0 = 0, y0 = 0;
    if (k == 0) {
      x0 = UniformInt(rng, 0, sw - o.crop_width);
      y0 = UniformInt(rng, 0, sh - o.crop_height);
      // The crop centre's ray at the middle of the depth range: sources are cropped around where it lands.
      const Eigen::Vector2d centre(x0 + 0.5 * o.crop_width, y0 + 0.5 * o.crop_height);
      const Eigen::Vector3d X_cam = scaled.unproject(centre, std::sqrt(view.depth_min * view.depth_max));
      centre_point = view.pose.inverse().apply(X_cam);
    } else {
      const Eigen::Vector3d x = view.pose.apply(centre_point);
      Eigen::Vector2d uv(0.5 * sw, 0.5 * sh);
      if (x.z() > 0.0) uv = scaled.project(x);
      const double jx = UniformIn(rng, -0.125, 0.125) * o.crop_width;
      const double jy = UniformIn(rng, -0.125, 0.125) * o.crop_height;
      x0 = std::clamp(static_cast<int>(std::lround(uv.x() + jx - 0.5 * o.crop_width)), 0, sw - o.crop_width);
      y0 = std::clamp(static_cast<int>(std::lround(uv.y() + jy - 0.5 * o.crop_height)), 0, sh - o.crop_height);
    }
    const cv::Mat resized = Resized(image, sw, sh, AreaOrLinear(image, sw));
    network::TrainingView out;
    out.name = view.name;
    out.camera = CroppedCamera(scaled, x0, y0, o.crop_width, o.crop_height);
    out.pose = view.pose;
    out.depth_min = view.depth_min;
    out.depth_max = view.depth_max;
    out.image = ToColourMap(resized(cv::Rect(x0, y0, o.crop_width, o.crop_height)));
    const double view_gain = o.colour_jitter && o.view_gain_jitter > 0.0
                                 ? UniformIn(rng, 1.0 - o.view_gain_jitter, 1.0 + o.view_gain_jitter)
                                 : 1.0;
    if (o.colour_jitter) ApplyJitter(jitter, view_gain, &out.image);
    group.views.push_back(std::move(out));
  }
  return group;
}

std::vector<network::TrainingGroup> TrainData::ValidationGroups(int max_groups) const {
  const TrainDataOptions& o = impl_->options;
  std::vector<network::TrainingGroup> groups;
  for (const CachedWorkspace& ws : impl_->workspaces) {
    if (!ws.summary.has_ground_truth) continue;
    const int count = std::min<int>(max_groups, static_cast<int>(ws.references.size()));
    for (int g = 0; g < count; ++g) {
      const int ref_index = ws.references[static_cast<size_t>(g) * ws.references.size() / count];
      const View& ref = ws.views[ref_index];
      std::vector<int> members{ref_index};
      members.insert(members.end(), ref.neighbors.begin(), ref.neighbors.begin() + (o.num_views - 1));
      network::TrainingGroup group;
      for (int m : members) {
        const View& view = ws.views[m];
        const Camera camera = view.camera.scaled_to_max_size(o.validation_max_size);
        network::TrainingView out;
        out.name = view.name;
        out.camera = camera;
        out.pose = view.pose;
        out.depth_min = view.depth_min;
        out.depth_max = view.depth_max;
        const cv::Mat& image = ws.images[m];
        out.image = ToColourMap(Resized(image, camera.width(), camera.height(), AreaOrLinear(image, camera.width())));
        out.gt_depth = ToDepthMap(Resized(ws.gt[m], camera.width(), camera.height(), cv::INTER_NEAREST));
        group.views.push_back(std::move(out));
      }
      groups.push_back(std::move(group));
    }
  }
  return groups;
}

}  // namespace train
}  // namespace mvs2
