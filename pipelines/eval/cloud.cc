#include "pipelines/eval/cloud.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <sstream>

#include <pcl/kdtree/kdtree_flann.h>
#include <pcl/point_types.h>

#include "colmap_plugin/ply_io.h"
#include "core/error.h"
#include "core/thread_pool.h"

namespace fs = std::filesystem;

namespace mvs2 {
namespace eval {

namespace {

double Median(std::vector<double> values) {
  if (values.empty()) return std::nan("");
  const size_t mid = values.size() / 2;
  std::nth_element(values.begin(), values.begin() + mid, values.end());
  if (values.size() % 2 == 1) return values[mid];
  const double upper = values[mid];
  return 0.5 * (upper + *std::max_element(values.begin(), values.begin() + mid));
}

double Mean(const std::vector<double>& values) {
  double sum = 0;
  for (const double v : values) sum += v;
  return values.empty() ? std::nan("") : sum / values.size();
}

double FractionBelow(const std::vector<double>& values, double tau) {
  size_t n = 0;
  for (const double v : values) n += v < tau ? 1 : 0;
  return values.empty() ? 0.0 : static_cast<double>(n) / values.size();
}

std::vector<Eigen::Vector3f> Crop(const std::vector<Eigen::Vector3f>& points, const Eigen::AlignedBox3d& box) {
  std::vector<Eigen::Vector3f> kept;
  for (const Eigen::Vector3f& p : points) {
    if (box.contains(p.cast<double>())) kept.push_back(p);
  }
  return kept;
}

std::string Number(double v) {
  if (!std::isfinite(v)) return "null";
  std::ostringstream out;
  out << std::setprecision(9) << v;
  return out.str();
}

}  // namespace

void CloudEvalOptions::Check() const {
  for (const double tau : taus) MVS2_CHECK(tau > 0 && std::isfinite(tau), "eval cloud: tau must be positive, got " << tau);
  MVS2_CHECK(!taus.empty() || !tau_fractions.empty(), "eval cloud: no thresholds (taus and tau_fractions both empty)");
  for (const double f : tau_fractions) {
    MVS2_CHECK(f > 0 && f < 1, "eval cloud: tau fraction must be in (0, 1), got " << f);
  }
  MVS2_CHECK(!crop || (!bbox.isEmpty() && (bbox.sizes().array() > 0).all()),
             "eval cloud: crop box is empty: [" << bbox.min().transpose() << "] - [" << bbox.max().transpose() << "]");
  MVS2_CHECK(num_threads >= -1, "eval cloud: num_threads must be -1 (all cores) or positive, got " << num_threads);
}

std::vector<Eigen::Vector3f> ReadPointCloud(const std::string& path) {
  MVS2_CHECK(fs::is_regular_file(path), "point cloud " << path << " does not exist");
  {
    std::ifstream in(path, std::ios::binary);
    std::string magic(4, '\0');
    in.read(&magic[0], 4);
    MVS2_CHECK(in.gcount() == 4 && (magic == "ply\n" || magic == "ply\r"),
               "point cloud " << path << " is not a PLY file (no 'ply' magic line)");
  }
  const std::vector<Eigen::Vector3f> cloud = colmap::ReadPlyPoints(path);
  MVS2_CHECK(!cloud.empty(), "point cloud " << path << " is empty (0 vertices)");
  std::vector<Eigen::Vector3f> points;
  points.reserve(cloud.size());
  size_t non_finite = 0;
  for (const Eigen::Vector3f& p : cloud) {
    if (p.allFinite()) {
      points.push_back(p);
    } else {
      ++non_finite;
    }
  }
  MVS2_CHECK(non_finite == 0, "point cloud " << path << " has " << non_finite << " non-finite points");
  MVS2_CHECK(!points.empty(), "point cloud " << path << " is empty (0 points)");
  return points;
}

std::vector<double> NearestDistances(const std::vector<Eigen::Vector3f>& reference,
                                     const std::vector<Eigen::Vector3f>& queries, int num_threads) {
  MVS2_CHECK(!reference.empty(), "nearest distances: the reference cloud is empty");
  pcl::PointCloud<pcl::PointXYZ>::Ptr cloud(new pcl::PointCloud<pcl::PointXYZ>);
  cloud->reserve(reference.size());
  for (const Eigen::Vector3f& p : reference) cloud->push_back(pcl::PointXYZ(p.x(), p.y(), p.z()));
  pcl::KdTreeFLANN<pcl::PointXYZ> tree;
  tree.setInputCloud(cloud);
  std::vector<double> distances(queries.size());
  const size_t chunk = 4096;
  ParallelFor((queries.size() + chunk - 1) / chunk, num_threads, [&](size_t c, int) {
    std::vector<int> index(1);
    std::vector<float> sq_distance(1);
    for (size_t i = c * chunk; i < std::min(queries.size(), (c + 1) * chunk); ++i) {
      const Eigen::Vector3f& q = queries[i];
      MVS2_CHECK(tree.nearestKSearch(pcl::PointXYZ(q.x(), q.y(), q.z()), 1, index, sq_distance) == 1,
                 "nearest distances: k-d tree search failed for point " << i);
      // The squared distance is in float; recompute in double from the point itself.
      distances[i] = (reference[index[0]].cast<double>() - q.cast<double>()).norm();
    }
  });
  return distances;
}

CloudEvalResult EvaluateCloud(const std::vector<Eigen::Vector3f>& gt_in, const std::vector<Eigen::Vector3f>& pred_in,
                              const CloudEvalOptions& options) {
  options.Check();
  MVS2_CHECK(!gt_in.empty(), "eval cloud: the ground-truth cloud is empty");
  MVS2_CHECK(!pred_in.empty(), "eval cloud: the predicted cloud is empty");
  CloudEvalResult result;
  const std::vector<Eigen::Vector3f> gt = options.crop ? Crop(gt_in, options.bbox) : gt_in;
  const std::vector<Eigen::Vector3f> pred = options.crop ? Crop(pred_in, options.bbox) : pred_in;
  result.num_gt = gt.size();
  result.num_pred = pred.size();
  result.num_gt_cropped = gt_in.size() - gt.size();
  result.num_pred_cropped = pred_in.size() - pred.size();
  MVS2_CHECK(!gt.empty(), "eval cloud: no ground-truth point lies inside the crop box");
  MVS2_CHECK(!pred.empty(), "eval cloud: no predicted point lies inside the crop box");

  Eigen::AlignedBox3d box;
  for (const Eigen::Vector3f& p : gt) box.extend(p.cast<double>());
  result.diagonal = box.diagonal().norm();

  const std::vector<double> accuracy = NearestDistances(gt, pred, options.num_threads);
  const std::vector<double> completeness = NearestDistances(pred, gt, options.num_threads);
  result.accuracy_mean = Mean(accuracy);
  result.accuracy_median = Median(accuracy);
  result.completeness_mean = Mean(completeness);
  result.completeness_median = Median(completeness);
  result.overall = 0.5 * (result.accuracy_mean + result.completeness_mean);

  std::vector<double> taus = options.taus;
  if (taus.empty()) {
    MVS2_CHECK(result.diagonal > 0, "eval cloud: the ground truth has a zero-size bounding box; give --tau explicitly");
    for (const double f : options.tau_fractions) taus.push_back(f * result.diagonal);
  }
  for (const double tau : taus) {
    TauScore score;
    score.tau = tau;
    score.fraction = result.diagonal > 0 ? tau / result.diagonal : std::nan("");
    score.precision = FractionBelow(accuracy, tau);
    score.recall = FractionBelow(completeness, tau);
    score.fscore = score.precision + score.recall > 0
                       ? 2 * score.precision * score.recall / (score.precision + score.recall)
                       : 0.0;
    result.scores.push_back(score);
  }
  return result;
}

CloudEvalResult EvaluateCloudFiles(const std::string& gt_path, const std::string& pred_path,
                                   const CloudEvalOptions& options) {
  options.Check();
  const std::vector<Eigen::Vector3f> gt = ReadPointCloud(gt_path);
  const std::vector<Eigen::Vector3f> pred = ReadPointCloud(pred_path);
  return EvaluateCloud(gt, pred, options);
}

Eigen::AlignedBox3d ParseBox(const std::string& text) {
  std::vector<double> values;
  std::stringstream in(text);
  std::string token;
  while (std::getline(in, token, ',')) {
    size_t used = 0;
    double v = 0;
    try {
      v = std::stod(token, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    MVS2_CHECK(used > 0 && token.find_first_not_of(" \t", used) == std::string::npos && std::isfinite(v),
               "bounding box '" << text << "': '" << token << "' is not a number");
    values.push_back(v);
  }
  MVS2_CHECK(values.size() == 6, "bounding box '" << text << "' needs 6 comma-separated numbers "
                                                   << "xmin,ymin,zmin,xmax,ymax,zmax, got " << values.size());
  const Eigen::Vector3d lo(values[0], values[1], values[2]), hi(values[3], values[4], values[5]);
  MVS2_CHECK((lo.array() < hi.array()).all(), "bounding box '" << text << "': each min must be below its max");
  return Eigen::AlignedBox3d(lo, hi);
}

std::string FormatCloudTable(const CloudEvalResult& r) {
  std::ostringstream out;
  out << std::setprecision(6);
  out << "points: truth " << r.num_gt << ", prediction " << r.num_pred;
  if (r.num_gt_cropped + r.num_pred_cropped > 0) {
    out << " (cropped away: truth " << r.num_gt_cropped << ", prediction " << r.num_pred_cropped << ")";
  }
  out << "\ntruth bounding-box diagonal: " << r.diagonal << "\n";
  out << std::left << std::setw(16) << "" << std::right << std::setw(14) << "mean" << std::setw(14) << "median" << "\n";
  out << std::left << std::setw(16) << "accuracy" << std::right << std::setw(14) << r.accuracy_mean << std::setw(14)
      << r.accuracy_median << "\n";
  out << std::left << std::setw(16) << "completeness" << std::right << std::setw(14) << r.completeness_mean
      << std::setw(14) << r.completeness_median << "\n";
  out << std::left << std::setw(16) << "overall" << std::right << std::setw(14) << r.overall << "\n";
  out << std::right << std::setw(14) << "tau" << std::setw(12) << "tau/diag" << std::setw(11) << "precision"
      << std::setw(9) << "recall" << std::setw(9) << "F-score" << "\n";
  for (const TauScore& s : r.scores) {
    out << std::setw(14) << std::setprecision(6) << s.tau << std::setw(12) << std::setprecision(4) << s.fraction
        << std::fixed << std::setprecision(4) << std::setw(11) << s.precision << std::setw(9) << s.recall
        << std::setw(9) << s.fscore << std::defaultfloat << "\n";
  }
  return out.str();
}

std::string CloudEvalJson(const CloudEvalResult& r) {
  std::ostringstream out;
  out << "{\n  \"num_gt\": " << r.num_gt << ",\n  \"num_pred\": " << r.num_pred << ",\n  \"num_gt_cropped\": "
      << r.num_gt_cropped << ",\n  \"num_pred_cropped\": " << r.num_pred_cropped << ",\n  \"diagonal\": "
      << Number(r.diagonal) << ",\n  \"accuracy\": {\"mean\": " << Number(r.accuracy_mean) << ", \"median\": "
      << Number(r.accuracy_median) << "},\n  \"completeness\": {\"mean\": " << Number(r.completeness_mean)
      << ", \"median\": " << Number(r.completeness_median) << "},\n  \"overall\": " << Number(r.overall)
      << ",\n  \"thresholds\": [";
  for (size_t i = 0; i < r.scores.size(); ++i) {
    const TauScore& s = r.scores[i];
    out << (i ? "," : "") << "\n    {\"tau\": " << Number(s.tau) << ", \"tau_fraction\": " << Number(s.fraction)
        << ", \"precision\": " << Number(s.precision) << ", \"recall\": " << Number(s.recall)
        << ", \"fscore\": " << Number(s.fscore) << "}";
  }
  out << "\n  ]\n}\n";
  return out.str();
}

}  // namespace eval
}  // namespace mvs2
