#include "pipelines/pipeline/presets.h"

#include "core/error.h"

namespace mvs2 {

QualityPreset GetQualityPreset(const std::string& name) {
  QualityPreset preset;
  preset.name = name;
  // Sources: the weights' own group size (num_views 0). D: on the held-out scenes of bench/run_depth_bench.sh
  // (sources 2) the shipped weights, trained at D = 48, score Abs Rel 0.076 / 0.065 / 0.061 / 0.064 at D = 48 /
  // 64 / 96 / 128, and 4 sources instead of 2 nearly double the error (docs/BENCHMARKS.md, "Depth").
  if (name == "fast") {
    preset.max_image_size = 800;
    preset.num_depths = 64;
    preset.num_views = 0;
    preset.fusion.min_num_pixels = 2;
  } else if (name == "default") {
    preset.max_image_size = 1600;
    preset.num_depths = 96;
    preset.num_views = 0;
    preset.fusion.min_num_pixels = 3;
  } else if (name == "high") {
    preset.max_image_size = 2400;
    preset.num_depths = 128;
    preset.num_views = 0;
    preset.fusion.min_num_pixels = 3;
    preset.fusion.max_reproj_error = 1.0;
    preset.filters.sor_neighbors = 16;
    preset.filters.sor_std_ratio = 3.0;
  } else {
    MVS2_THROW("--quality must be fast, default or high, got '" << name << "'");
  }
  return preset;
}

}  // namespace mvs2
