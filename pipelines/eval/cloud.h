// `mvs2 eval cloud`: a reconstructed point cloud against a ground-truth cloud, DTU / ETH3D style.
//   accuracy     distance of each predicted point to the nearest truth point (mean, median)
//   completeness distance of each truth point to the nearest predicted point (mean, median)
//   overall      (mean accuracy + mean completeness) / 2
//   precision(tau) = fraction of predicted points within tau of the truth, recall(tau) = fraction of truth
//   points within tau of the prediction, F(tau) = 2 P R / (P + R).
// Nearest neighbours come from PCL k-d trees, queried in parallel.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace mvs2 {
namespace eval {

struct CloudEvalOptions {
  // Thresholds in scene units; empty = tau_fractions times the diagonal of the truth's bounding box. The
  // smallest default (0.2% of the diagonal) is about 4x the sample spacing of the default gt/points.ply of
  // mvs2 synth, so a perfect reconstruction scores near 1 at every default threshold.
  std::vector<double> taus;
  std::vector<double> tau_fractions = {0.002, 0.005, 0.01, 0.02};
  // When set, both clouds are cropped to this box first (e.g. scene.json's "bbox" of a synthetic scene).
  bool crop = false;
  Eigen::AlignedBox3d bbox;
  // -1 = all cores.
  int num_threads = -1;
  void Check() const;
};

struct TauScore {
  double tau = 0;
  double fraction = 0;  // tau / diagonal
  double precision = 0, recall = 0, fscore = 0;
};

struct CloudEvalResult {
  size_t num_gt = 0, num_pred = 0;                  // points evaluated (after cropping)
  size_t num_gt_cropped = 0, num_pred_cropped = 0;  // points removed by the crop
  double diagonal = 0;                              // of the evaluated truth's bounding box
  double accuracy_mean = 0, accuracy_median = 0;
  double completeness_mean = 0, completeness_median = 0;
  double overall = 0;
  std::vector<TauScore> scores;
};

// Reads the vertex positions of any PLY point cloud (ASCII or binary, any extra properties; colmap_plugin/ply_io.h).
// Throws naming the file when it is missing, not a PLY, has no x/y/z vertex properties or no points.
std::vector<Eigen::Vector3f> ReadPointCloud(const std::string& path);

// For every query, the distance to its nearest reference point. `reference` must not be empty.
std::vector<double> NearestDistances(const std::vector<Eigen::Vector3f>& reference,
                                     const std::vector<Eigen::Vector3f>& queries, int num_threads = -1);

// Throws when either cloud is empty (after cropping).
CloudEvalResult EvaluateCloud(const std::vector<Eigen::Vector3f>& gt, const std::vector<Eigen::Vector3f>& pred,
                              const CloudEvalOptions& options);
CloudEvalResult EvaluateCloudFiles(const std::string& gt_path, const std::string& pred_path,
                                   const CloudEvalOptions& options);

// "xmin,ymin,zmin,xmax,ymax,zmax" (as scene.json's "bbox_arg"); throws on anything else.
Eigen::AlignedBox3d ParseBox(const std::string& text);

std::string FormatCloudTable(const CloudEvalResult& result);
std::string CloudEvalJson(const CloudEvalResult& result);

}  // namespace eval
}  // namespace mvs2
