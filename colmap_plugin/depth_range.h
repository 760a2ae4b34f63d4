// Per-view depth ranges from the sparse points a view sees: robust percentiles of their z-depths, widened by a
// margin, so that the plane sweep of the network covers the scene without wasting planes on outliers.
#pragma once

#include <iosfwd>
#include <string>
#include <vector>

#include "colmap_plugin/sparse_model.h"
#include "core/view.h"

namespace mvs2 {
namespace colmap {

struct DepthRangeOptions {
  // Percentiles (0-100) of the observed points' depths taken as the near and far bounds. 1 and 99 drop the odd
  // mismatched point in front of or behind the object, which would otherwise stretch the sweep.
  double low_percentile = 1.0;
  double high_percentile = 99.0;
  // Relative widening: [near * (1 - margin), far * (1 + margin)], for surfaces between the sparse points.
  double margin = 0.1;
  // A view observing fewer points (with positive depth) than this gets a fallback range and a warning: first
  // from every model point that projects into it, else the union of the other views' ranges.
  int min_num_points = 20;

  // Throws naming the bad field and its value.
  void Check() const;
};

struct DepthRange {
  double depth_min = 0.0;
  double depth_max = 0.0;
  int num_points = 0;  // observed points with positive depth that the range was computed from
  enum class Source { kObserved, kProjected, kOtherViews } source = Source::kObserved;
};

// One range per image, in image file order. Each fallback writes one warning line (naming the image, the number
// of points and what was used) to `log` when it is not null, and to `warnings` when it is not null. Throws when
// no view has enough points to give any range.
std::vector<DepthRange> ComputeDepthRanges(const Reconstruction& model, const DepthRangeOptions& options,
                                           std::ostream* log = nullptr,
                                           std::vector<std::string>* warnings = nullptr);

// Sets depth_min/depth_max of every view of `views` (matched to the model's images by name; a view that is not
// in the model throws).
void SetDepthRanges(const Reconstruction& model, const DepthRangeOptions& options, ViewSet* views,
                    std::ostream* log = nullptr);

// The p-th percentile (0-100) of `values`, linearly interpolated between order statistics; values is reordered.
double Percentile(std::vector<double>* values, double p);

}  // namespace colmap
}  // namespace mvs2
