// Training data for `mvs2 train`: COLMAP workspaces (images/ + sparse/, binary or text) turned into view groups
// for network::Trainer. A workspace's images are decoded once and cached in memory, downscaled, so that drawing
// a group (random scale, random crop, colour jitter) costs milliseconds.
//
//   W/images/NAME           the photos (any OpenCV-readable format), pinhole cameras (undistorted)
//   W/sparse/ or sparse/0/  the model; its points3D may be empty
//   W/depth_ranges.txt      optional "NAME DMIN DMAX" per line ('#' comments): overrides the sparse points
//   W/gt/depth/NAME.bin     optional ground-truth depth (mvs2 synth), used by validation
#pragma once

#include <cstdint>
#include <iosfwd>
#include <memory>
#include <string>
#include <vector>

#include "core/view.h"
#include "network/training.h"

namespace mvs2 {
namespace train {

struct TrainDataOptions {
  // Cached images are downscaled so that max(width, height) <= this (cameras scaled to match).
  int max_image_size = 640;
  // Size of every view of a training group (the network's input).
  int crop_width = 160;
  int crop_height = 128;
  // Random scale of the cached image before cropping, uniform in [min_scale, max_scale]; raised where needed so
  // that the scaled image still holds the crop.
  double min_scale = 0.35;
  double max_scale = 1.0;
  // Views per group (the reference + num_views - 1 sources).
  int num_views = 3;
  // The sources are drawn among the reference's best `neighbor_pool` neighbours.
  int neighbor_pool = 4;
  // Colour jitter of a whole group (the same for its views, so the photometric loss stays valid): gain in
  // [1 - brightness_jitter, 1 + brightness_jitter], contrast around the mean and saturation likewise. Per view,
  // an extra gain in [1 - view_gain_jitter, 1 + view_gain_jitter] (exposure differences between photos).
  bool colour_jitter = true;
  double brightness_jitter = 0.2;
  double contrast_jitter = 0.2;
  double saturation_jitter = 0.2;
  double view_gain_jitter = 0.0;
  // Neighbours from camera geometry (workspaces without sparse points): candidates whose viewing direction is
  // within this angle of the reference's and that see the reference's central point.
  double max_view_angle_deg = 60.0;
  // Validation images: downscaled so that max(width, height) <= this.
  int validation_max_size = 320;
  // Read W/gt/depth when present (validation); training data leaves it out to save memory.
  bool load_ground_truth = true;
  // Everything random about a group is a function of (seed, iteration).
  uint64_t seed = 1;

  // Throws naming the bad field and its value.
  void Check() const;
};

// What was read from one workspace, for logs and the training report.
struct WorkspaceSummary {
  std::string path;
  int num_views = 0;
  int num_references = 0;  // views with at least num_views - 1 neighbours (the others are only sources)
  int num_points = 0;      // sparse points
  int image_width = 0;     // cached size of the first image
  int image_height = 0;
  bool has_ground_truth = false;  // gt/depth was read (load_ground_truth and present)
  std::string depth_range_source;  // "depth_ranges.txt" or "sparse points"
  std::string neighbor_source;     // "sparse points", "camera geometry" or both
};

class TrainData {
 public:
  // Reads every workspace (throws naming the folder and the problem: no images/, no model, an unreadable or
  // mis-sized image, a view without depth range). Progress and fallbacks go to `log` when not null.
  TrainData(const std::vector<std::string>& workspaces, const TrainDataOptions& options, std::ostream* log = nullptr);
  ~TrainData();
  TrainData(const TrainData&) = delete;
  TrainData& operator=(const TrainData&) = delete;

  const TrainDataOptions& options() const;
  const std::vector<WorkspaceSummary>& workspaces() const;
  // Reference views over all workspaces: the iterations of one epoch.
  int64_t num_references() const;
  // The group of iteration `iteration`: epoch e = iteration / num_references() visits every reference once in
  // an order shuffled by (seed, e); crops, scale and jitter are drawn from (seed, iteration). Const and
  // deterministic, so a resumed run draws exactly what the uninterrupted one would have.
  network::TrainingGroup Sample(int64_t iteration) const;
  // Uncropped groups for validation from the workspaces that have ground truth: up to `max_groups` per
  // workspace, references spread evenly over its views, each with its best neighbours, images downscaled to
  // validation_max_size, gt_depth filled. Empty when no workspace has ground truth.
  std::vector<network::TrainingGroup> ValidationGroups(int max_groups) const;
  // The views (cached-size cameras, depth ranges, neighbours) of workspace k.
  const ViewSet& views(int workspace) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Neighbours from camera geometry alone: for each view, the others that see the point on its optical axis at
// the middle of its depth range with a viewing direction within max_view_angle_deg, best first by the
// triangulation-angle score of colmap_plugin's view selection at that point. Views need depth ranges.
std::vector<std::vector<int>> GeometricNeighbors(const ViewSet& views, double max_view_angle_deg, int max_neighbors);

// Reads "NAME DMIN DMAX" lines ('#' comments, blank lines) into the views' depth ranges; every view must be
// listed and every name must be a view. Throws naming the file, the line and the value.
void ReadDepthRanges(const std::string& path, ViewSet* views);

}  // namespace train
}  // namespace mvs2
