#include "pipelines/eval/depth.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iomanip>
#include <iostream>
#include <sstream>

#include "colmap_plugin/dense_io.h"
#include "colmap_plugin/sparse_model.h"
#include "core/depth_geometry.h"
#include "core/error.h"

namespace fs = std::filesystem;

namespace mvs2 {
namespace eval {

void DepthErrorAccumulator::AddPair(double gt, double pred) {
  const double diff = pred - gt;
  ++num_valid_;
  abs_rel_ += std::abs(diff) / gt;
  abs_diff_ += std::abs(diff);
  sq_rel_ += diff * diff / gt;
  sq_ += diff * diff;
  const double log_diff = std::log(pred) - std::log(gt);
  sq_log_ += log_diff * log_diff;
  const double ratio = std::max(pred / gt, gt / pred);
  if (ratio < 1.25) ++delta_[0];
  if (ratio < 1.25 * 1.25) ++delta_[1];
  if (ratio < 1.25 * 1.25 * 1.25) ++delta_[2];
}

void DepthErrorAccumulator::Merge(const DepthErrorAccumulator& o) {
  num_gt_ += o.num_gt_;
  num_pred_ += o.num_pred_;
  num_valid_ += o.num_valid_;
  abs_rel_ += o.abs_rel_;
  abs_diff_ += o.abs_diff_;
  sq_rel_ += o.sq_rel_;
  sq_ += o.sq_;
  sq_log_ += o.sq_log_;
  for (int k = 0; k < 3; ++k) delta_[k] += o.delta_[k];
}

DepthMetrics DepthErrorAccumulator::Finish() const {
  DepthMetrics m;
  m.num_gt = num_gt_;
  m.num_pred = num_pred_;
  m.num_valid = num_valid_;
  m.completeness = num_gt_ > 0 ? static_cast<double>(num_valid_) / num_gt_ : 0.0;
  if (num_valid_ == 0) {
    const double nan = std::nan("");
    m.abs_rel = m.abs_diff = m.sq_rel = m.rmse = m.rmse_log = m.delta1 = m.delta2 = m.delta3 = nan;
    return m;
  }
  const double n = static_cast<double>(num_valid_);
  m.abs_rel = abs_rel_ / n;
  m.abs_diff = abs_diff_ / n;
  m.sq_rel = sq_rel_ / n;
  m.rmse = std::sqrt(sq_ / n);
  m.rmse_log = std::sqrt(sq_log_ / n);
  m.delta1 = delta_[0] / n;
  m.delta2 = delta_[1] / n;
  m.delta3 = delta_[2] / n;
  return m;
}

DepthMap ResampleDepth(const DepthMap& gt, int width, int height, const std::string& what) {
  MVS2_CHECK(!gt.empty() && width > 0 && height > 0,
             what << ": cannot compare a " << width << "x" << height << " prediction with a " << gt.width() << "x"
                  << gt.height() << " ground truth");
  if (gt.width() == width && gt.height() == height) return gt;
  const double sx = static_cast<double>(width) / gt.width(), sy = static_cast<double>(height) / gt.height();
  // Same scale in both directions, up to COLMAP's rounding of each size to whole pixels.
  MVS2_CHECK(std::abs(gt.width() * sy - width) <= 1.0 && std::abs(gt.height() * sx - height) <= 1.0,
             what << ": size mismatch: prediction " << width << "x" << height << " is not a uniform scaling of the "
                  << gt.width() << "x" << gt.height() << " ground truth");
  DepthMap out(width, height);
  // The image point a prediction pixel samples, in the ground truth's (scaled) camera: the nearest truth pixel.
  for (int r = 0; r < height; ++r) {
    for (int c = 0; c < width; ++c) {
      const Eigen::Vector2d point = MapPixelToImagePoint(r, c).cwiseQuotient(Eigen::Vector2d(sx, sy));
      const Eigen::Vector2i g = ImagePointToMapPixel(point);
      out.at(r, c) = gt.at(std::clamp(g.y(), 0, gt.height() - 1), std::clamp(g.x(), 0, gt.width() - 1));
    }
  }
  return out;
}

DepthErrorAccumulator CompareDepthMaps(const DepthMap& gt_full, const DepthMap& pred, const std::string& what) {
  const DepthMap gt = ResampleDepth(gt_full, pred.width(), pred.height(), what);
  DepthErrorAccumulator acc;
  for (int r = 0; r < pred.height(); ++r) {
    for (int c = 0; c < pred.width(); ++c) {
      const float g = gt.at(r, c), d = pred.at(r, c);
      const bool gt_valid = g > 0 && std::isfinite(g);
      const bool pred_valid = d > 0 && std::isfinite(d);
      if (gt_valid) acc.AddGroundTruthPixel();
      if (pred_valid) acc.AddPredictedPixel();
      if (gt_valid && pred_valid) acc.AddPair(g, d);
    }
  }
  return acc;
}

void DepthEvalOptions::Check() const {
  MVS2_CHECK(type == "geometric" || type == "photometric",
             "eval depth: type must be geometric or photometric, got '" << type << "'");
}

DepthEvalResult EvaluateDepth(const std::string& gt_dir, const std::string& workspace, const DepthEvalOptions& options) {
  options.Check();
  MVS2_CHECK(fs::is_directory(gt_dir + "/gt/depth"),
             "eval depth: " << gt_dir << " has no gt/depth folder (expected the output of mvs2 synth)");
  MVS2_CHECK(fs::is_directory(workspace + "/stereo/depth_maps"),
             "eval depth: " << workspace << " has no stereo/depth_maps folder (expected a COLMAP dense workspace)");
  const colmap::Reconstruction model = colmap::ReadSparseModel(gt_dir + "/sparse");
  DepthEvalResult result;
  result.type = options.type;
  DepthErrorAccumulator overall;
  for (const colmap::Image& image : model.images) {
    const std::string gt_path = gt_dir + "/gt/depth/" + image.name + ".bin";
    const std::string pred_path = workspace + "/stereo/depth_maps/" + image.name + "." + options.type + ".bin";
    MVS2_CHECK(fs::exists(gt_path), "eval depth: missing ground-truth depth map " << gt_path);
    if (!fs::exists(pred_path)) {
      MVS2_CHECK(options.skip_missing, "eval depth: missing predicted depth map " << pred_path
                                                                               << " (--skip_missing to leave the view out)");
      std::cerr << "eval depth: skipping " << image.name << ": no predicted map " << pred_path << std::endl;
      result.skipped.push_back(image.name);
      continue;
    }
    const DepthMap gt = colmap::ReadDepthMap(gt_path);
    const DepthMap pred = colmap::ReadDepthMap(pred_path);
    const DepthErrorAccumulator acc = CompareDepthMaps(gt, pred, pred_path + " vs " + gt_path);
    overall.Merge(acc);
    result.names.push_back(image.name);
    result.per_view.push_back(acc.Finish());
  }
  MVS2_CHECK(!result.names.empty(), "eval depth: no view of " << gt_dir << " has a predicted " << options.type
                                                             << " depth map in " << workspace);
  result.overall = overall.Finish();
  return result;
}

namespace {

void Row(std::ostream& out, const std::string& name, const DepthMetrics& m) {
  out << std::left << std::setw(18) << name << std::right << std::fixed << std::setprecision(4) << std::setw(9)
      << m.abs_rel << std::setw(10) << m.abs_diff << std::setw(10) << m.sq_rel << std::setw(10) << m.rmse << std::setw(10)
      << m.rmse_log << std::setw(8) << std::setprecision(3) << m.delta1 << std::setw(10) << m.delta2 << std::setw(10)
      << m.delta3 << std::setw(8) << m.completeness << std::setw(10) << m.num_valid << "\n";
}

std::string Number(double v) {
  if (!std::isfinite(v)) return "null";
  std::ostringstream out;
  out << std::setprecision(9) << v;
  return out.str();
}

std::string MetricsJson(const DepthMetrics& m) {
  std::ostringstream out;
  out << "{\"abs_rel\": " << Number(m.abs_rel) << ", \"abs_diff\": " << Number(m.abs_diff) << ", \"sq_rel\": "
      << Number(m.sq_rel) << ", \"rmse\": " << Number(m.rmse) << ", \"rmse_log\": " << Number(m.rmse_log)
      << ", \"delta_1.25\": " << Number(m.delta1) << ", \"delta_1.25^2\": " << Number(m.delta2)
      << ", \"delta_1.25^3\": " << Number(m.delta3) << ", \"completeness\": " << Number(m.completeness)
      << ", \"num_gt\": " << m.num_gt << ", \"num_pred\": " << m.num_pred << ", \"num_valid\": " << m.num_valid << "}";
  return out.str();
}

}  // namespace

std::string FormatDepthTable(const DepthEvalResult& result) {
  std::ostringstream out;
  out << "depth maps: " << result.type << ", " << result.names.size() << " views";
  if (!result.skipped.empty()) out << ", " << result.skipped.size() << " skipped (no prediction)";
  out << "\n";
  out << std::left << std::setw(18) << "view" << std::right << std::setw(9) << "AbsRel" << std::setw(10) << "AbsDiff"
      << std::setw(10) << "SqRel" << std::setw(10) << "RMSE" << std::setw(10) << "RMSElog" << std::setw(8) << "d<1.25"
      << std::setw(10) << "d<1.25^2" << std::setw(10) << "d<1.25^3" << std::setw(8) << "compl" << std::setw(10) << "pixels"
      << "\n";
  for (size_t i = 0; i < result.names.size(); ++i) Row(out, result.names[i], result.per_view[i]);
  Row(out, "overall", result.overall);
  return out.str();
}

std::string DepthEvalJson(const DepthEvalResult& result) {
  std::ostringstream out;
  out << "{\n  \"type\": \"" << result.type << "\",\n  \"overall\": " << MetricsJson(result.overall) << ",\n  \"views\": {";
  for (size_t i = 0; i < result.names.size(); ++i) {
    out << (i ? ",\n" : "\n") << "    \"" << result.names[i] << "\": " << MetricsJson(result.per_view[i]);
  }
  out << "\n  },\n  \"skipped\": [";
  for (size_t i = 0; i < result.skipped.size(); ++i) out << (i ? ", " : "") << "\"" << result.skipped[i] << "\"";
  out << "]\n}\n";
  return out.str();
}

}  // namespace eval
}  // namespace mvs2
