// `mvs2 eval depth`: predicted depth maps of a COLMAP dense workspace against exact ground truth, with the
// metrics of the MVS2 paper (and of monocular-depth work before it):
//   Abs Rel = mean |d - g| / g        Abs Diff = mean |d - g|        Sq Rel = mean (d - g)^2 / g
//   RMSE = sqrt(mean (d - g)^2)       RMSE log = sqrt(mean (ln d - ln g)^2)
//   delta < 1.25^k = fraction of pixels with max(d / g, g / d) < 1.25^k, k = 1, 2, 3
// over the pixels valid in both maps, plus completeness = valid-in-both / valid-in-ground-truth.
// A prediction at another resolution is compared at its own resolution: the ground truth is resampled with
// the scaled intrinsics (nearest ground-truth pixel to each predicted pixel's sample point, so no depths are mixed
// across discontinuities); the two must have the same aspect ratio up to rounding.
#pragma once

#include <string>
#include <vector>

#include "core/map.h"

namespace mvs2 {
namespace eval {

struct DepthMetrics {
  size_t num_gt = 0;     // ground-truth pixels with depth
  size_t num_pred = 0;   // predicted pixels with depth
  size_t num_valid = 0;  // pixels with both: the metrics average over these
  double abs_rel = 0, abs_diff = 0, sq_rel = 0, rmse = 0, rmse_log = 0;
  double delta1 = 0, delta2 = 0, delta3 = 0;
  double completeness = 0;
};

// Running sums of the metrics, so views can be pooled exactly.
class DepthErrorAccumulator {
 public:
  void AddGroundTruthPixel() { ++num_gt_; }
  void AddPredictedPixel() { ++num_pred_; }
  // A pixel valid in both (both depths positive and finite).
  void AddPair(double gt, double pred);
  void Merge(const DepthErrorAccumulator& other);
  DepthMetrics Finish() const;

 private:
  size_t num_gt_ = 0, num_pred_ = 0, num_valid_ = 0;
  double abs_rel_ = 0, abs_diff_ = 0, sq_rel_ = 0, sq_ = 0, sq_log_ = 0;
  size_t delta_[3] = {0, 0, 0};
};

// The ground truth resampled to width x height (nearest pixel under the scaled intrinsics). Throws naming
// `what` when the aspect ratios differ by more than a rounding pixel.
DepthMap ResampleDepth(const DepthMap& gt, int width, int height, const std::string& what);

// Compares one prediction with its ground truth (resampled when the sizes differ). `what` names them in errors.
DepthErrorAccumulator CompareDepthMaps(const DepthMap& gt, const DepthMap& pred, const std::string& what);

struct DepthEvalOptions {
  // Which of COLMAP's maps to read: "geometric" or "photometric".
  std::string type = "geometric";
  // Views without a predicted map: false = error; true = skip them, logged and counted (they are left out of
  // the overall metrics, completeness included).
  bool skip_missing = false;
  void Check() const;
};

struct DepthEvalResult {
  std::vector<std::string> names;         // evaluated views, in the ground truth's model order
  std::vector<DepthMetrics> per_view;
  DepthMetrics overall;                   // pooled over all pixels of all evaluated views
  std::vector<std::string> skipped;       // views without a prediction (skip_missing)
  std::string type;
};

// gt_dir: a `mvs2 synth` output (sparse/ for the view list, gt/depth/NAME.bin); workspace: a COLMAP dense
// workspace with stereo/depth_maps/NAME.TYPE.bin.
DepthEvalResult EvaluateDepth(const std::string& gt_dir, const std::string& workspace, const DepthEvalOptions& options);

std::string FormatDepthTable(const DepthEvalResult& result);
std::string DepthEvalJson(const DepthEvalResult& result);

}  // namespace eval
}  // namespace mvs2
