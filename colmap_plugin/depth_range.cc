#include "colmap_plugin/depth_range.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <ostream>
#include <sstream>
#include <unordered_map>

#include "core/error.h"

namespace mvs2 {
namespace colmap {

void DepthRangeOptions::Check() const {
  MVS2_CHECK(low_percentile >= 0 && low_percentile < high_percentile && high_percentile <= 100,
             "DepthRangeOptions: need 0 <= low_percentile < high_percentile <= 100, got low_percentile "
                 << low_percentile << ", high_percentile " << high_percentile);
  MVS2_CHECK(margin >= 0 && margin < 1, "DepthRangeOptions: margin must be in [0, 1), got " << margin);
  MVS2_CHECK(min_num_points >= 1, "DepthRangeOptions: min_num_points must be at least 1, got " << min_num_points);
}

double Percentile(std::vector<double>* values, double p) {
  MVS2_CHECK(!values->empty(), "percentile of an empty set");
  MVS2_CHECK(p >= 0 && p <= 100, "percentile " << p << " is not in [0, 100]");
  std::sort(values->begin(), values->end());
  const double position = p / 100.0 * (values->size() - 1);
  const size_t lo = static_cast<size_t>(std::floor(position));
  const size_t hi = std::min(lo + 1, values->size() - 1);
  const double w = position - lo;
  return (1 - w) * (*values)[lo] + w * (*values)[hi];
}

namespace {

DepthRange RangeFromDepths(std::vector<double> depths, const DepthRangeOptions& options, DepthRange::Source source) {
  DepthRange range;
  range.num_points = static_cast<int>(depths.size());
  range.source = source;
  const double low = Percentile(&depths, options.low_percentile);
  const double high = Percentile(&depths, options.high_percentile);
  range.depth_min = low * (1 - options.margin);
  range.depth_max = high * (1 + options.margin);
  // A single point (or a flat set) gives low == high: widen so the range is never empty.
  if (!(range.depth_max > range.depth_min)) range.depth_max = range.depth_min * (1 + 2 * std::max(options.margin, 0.05));
  return range;
}

}  // namespace

std::vector<DepthRange> ComputeDepthRanges(const Reconstruction& model, const DepthRangeOptions& options,
                                           std::ostream* log, std::vector<std::string>* warnings) {
  options.Check();
  std::unordered_map<uint64_t, const Point3D*> points;
  for (const Point3D& point : model.points3D) points[point.point3D_id] = &point;
  std::vector<DepthRange> ranges(model.images.size());
  std::vector<bool> has_range(model.images.size(), false);
  std::vector<int> observed_counts(model.images.size(), 0);
  // A model read without 2D points: every image's observed points from the tracks, which in a checked model
  // are the same observations (so the same depths, and after sorting the same ranges, to the bit).
  // Indices into points3D (4 bytes an observation: a ring's tracks hold many).
  std::vector<std::vector<uint32_t>> observed;
  if (!model.has_points2D) {
    MVS2_CHECK(model.points3D.size() <= std::numeric_limits<uint32_t>::max(),
               "ComputeDepthRanges: " << model.points3D.size() << " points is more than it can index");
    std::unordered_map<uint32_t, size_t> image_index;
    for (size_t i = 0; i < model.images.size(); ++i) image_index.emplace(model.images[i].image_id, i);
    observed.resize(model.images.size());
    for (size_t k = 0; k < model.points3D.size(); ++k) {
      for (const TrackElement& element : model.points3D[k].track) {
        const auto it = image_index.find(element.image_id);
        if (it != image_index.end()) observed[it->second].push_back(static_cast<uint32_t>(k));
      }
    }
  }
  for (size_t i = 0; i < model.images.size(); ++i) {
    const Image& image = model.images[i];
    std::vector<double> depths;
    const auto add = [&](const Point3D& point) {
      const double z = image.pose.apply(point.xyz).z();
      if (z > 0) depths.push_back(z);
    };
    if (!model.has_points2D) {
      for (const uint32_t k : observed[i]) add(model.points3D[k]);
      std::vector<uint32_t>().swap(observed[i]);
    }
    for (const Point2D& p2 : image.points2D) {
      if (!p2.HasPoint3D()) continue;
      const auto it = points.find(p2.point3D_id);
      if (it == points.end()) continue;  // Check() rejects such models; tolerate unchecked ones
      add(*it->second);
    }
    observed_counts[i] = static_cast<int>(depths.size());
    if (static_cast<int>(depths.size()) >= options.min_num_points) {
      ranges[i] = RangeFromDepths(std::move(depths), options, DepthRange::Source::kObserved);
      has_range[i] = true;
    }
  }
  auto warn = [&](const std::string& message) {
    if (log != nullptr) *log << "warning: " << message << std::endl;
    if (warnings != nullptr) warnings->push_back(message);
  };
  // Fallback 1: every model point in front of the camera that projects into the image, occluded or not.
  for (size_t i = 0; i < model.images.size(); ++i) {
    if (has_range[i]) continue;
    const Image& image = model.images[i];
    const Camera& camera = model.cameras.at(image.camera_id);
    std::vector<double> depths;
    for (const Point3D& point : model.points3D) {
      const Eigen::Vector3d xc = image.pose.apply(point.xyz);
      if (xc.z() <= 0) continue;
      // K only: distortion barely moves a point across the image border, and this is a fallback.
      const Eigen::Vector2d uv(camera.fx() * xc.x() / xc.z() + camera.cx(), camera.fy() * xc.y() / xc.z() + camera.cy());
      if (camera.InImage(uv)) depths.push_back(xc.z());
    }
    if (static_cast<int>(depths.size()) >= options.min_num_points) {
      ranges[i] = RangeFromDepths(std::move(depths), options, DepthRange::Source::kProjected);
      has_range[i] = true;
      std::ostringstream message;
      message << "image '" << image.name << "' observes " << observed_counts[i] << " sparse points (fewer than "
              << options.min_num_points << "): depth range [" << ranges[i].depth_min << ", " << ranges[i].depth_max
              << "] from the " << ranges[i].num_points << " model points that project into it";
      warn(message.str());
    }
  }
  // Fallback 2: the union of the ranges of the views that have one.
  double union_min = 0, union_max = 0;
  bool any = false;
  for (size_t i = 0; i < ranges.size(); ++i) {
    if (!has_range[i]) continue;
    union_min = any ? std::min(union_min, ranges[i].depth_min) : ranges[i].depth_min;
    union_max = any ? std::max(union_max, ranges[i].depth_max) : ranges[i].depth_max;
    any = true;
  }
  for (size_t i = 0; i < ranges.size(); ++i) {
    if (has_range[i]) continue;
    MVS2_CHECK(any, "no image of the model sees " << options.min_num_points << " or more sparse points (image '"
                                                  << model.images[i].name << "' sees " << observed_counts[i]
                                                  << "): cannot derive any depth range"
                                                  << (model.points3D.empty()
                                                          ? " (the model has no 3D points: for known poses, "
                                                            "triangulate them first with colmap point_triangulator)"
                                                          : ""));
    ranges[i].depth_min = union_min;
    ranges[i].depth_max = union_max;
    ranges[i].num_points = observed_counts[i];
    ranges[i].source = DepthRange::Source::kOtherViews;
    std::ostringstream message;
    message << "image '" << model.images[i].name << "' observes " << observed_counts[i] << " sparse points (fewer than "
            << options.min_num_points << ") and too few project into it: depth range [" << union_min << ", "
            << union_max << "] is the union of the other views' ranges";
    warn(message.str());
  }
  return ranges;
}

void SetDepthRanges(const Reconstruction& model, const DepthRangeOptions& options, ViewSet* views,
                    std::ostream* log) {
  const std::vector<DepthRange> ranges = ComputeDepthRanges(model, options, log);
  for (size_t v = 0; v < views->size(); ++v) {
    View& view = (*views)[v];
    const int i = model.FindImageByName(view.name);
    MVS2_CHECK(i >= 0, "view '" << view.name << "' is not an image of the sparse model");
    view.depth_min = ranges[i].depth_min;
    view.depth_max = ranges[i].depth_max;
  }
}

}  // namespace colmap
}  // namespace mvs2
