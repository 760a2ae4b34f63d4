// The quality presets of mvs2-pipeline (--quality fast|default|high): what each fixes, in one place
// (docs/PIPELINE.md has the table).
#pragma once

#include <string>

#include "fusion/fusion.h"
#include "fusion/point_filters.h"

namespace mvs2 {

// The settings a quality preset fixes.
struct QualityPreset {
  std::string name;
  int max_image_size = 1600;  // image_undistorter's longest side
  int num_depths = 96;        // depth planes of the network
  int num_views = 0;          // source views per reference; 0 = the weights' group size minus one
  int filter_views = 0;       // neighbours the geometric filter checks against; 0 = the sources, -1 = all
  int refine_views = 0;       // photometric refinement of the depth against this many neighbours; 0 = off
  int refine_wide = 0;        // the refinement's wide search: depths swept where the local one fails; 0 = off
  int refine_propagation = 0; // the refinement's patch-match propagation rounds; 0 = off
  int refine_fallback_views = 0;  // then the unconfirmed pixels against this many further neighbours; 0 = off
  bool refine_polish = false;     // a last local search around the planes the propagation moved pixels to
  double refine_bilateral = 0.0;  // the refinement's bilateral NCC: sigma of its grey weight (levels); 0 = off
  double refine_perturb = 0.0;    // the propagation's random refinement of planes scoring under this; 0 = off
  fusion::FusionOptions fusion;
  fusion::PointFilterOptions filters;
};

// "fast", "default" or "high"; anything else throws naming it.
QualityPreset GetQualityPreset(const std::string& name);

}  // namespace mvs2
