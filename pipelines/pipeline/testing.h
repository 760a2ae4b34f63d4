// Test fixtures of pipelines/pipeline (tests only): the tiny rendered scene and the tiny untrained network that
// pipeline_test and soak_test run the real mvs2-pipeline binary on.
#pragma once

#include <string>

#include <torch/torch.h>

#include "network/checkpoint.h"
#include "network/network_options.h"
#include "pipelines/synth/render.h"
#include "pipelines/synth/writer.h"

namespace mvs2 {
namespace pipeline {
namespace testing {

// A small untrained network of the default architecture's shape, D = 16.
inline network::NetworkOptions TinyNetwork() {
  network::NetworkOptions options;
  options.num_depths = 16;
  options.base_channels = 2;
  options.feature_channels = 4;
  options.guidance_channels = 4;
  options.regularizer_channels = 2;
  options.spn_iterations = 2;
  return options;
}

// TinyNetwork() with seed 3, saved to `path`.
inline void WriteTinyCheckpoint(const std::string& path) {
  torch::manual_seed(3);
  network::MVS2Net model(TinyNetwork());
  model->eval();
  network::SaveCheckpoint(path, model);
}

// The 6-view 160x120 synthetic scene (exact sparse model, 1500 sparse and 3000 ground-truth points) in `dir`.
inline void WriteSmallScene(const std::string& dir) {
  synth::SynthOptions options;
  options.num_views = 6;
  options.width = 160;
  options.height = 120;
  options.supersample = 1;
  options.num_sparse_points = 1500;
  options.num_gt_points = 3000;
  options.occlusion_neighbors = 0;
  options.num_threads = 2;
  options.verbose = false;
  synth::WriteSynthScene(synth::RenderScene(options), dir);
}

}  // namespace testing
}  // namespace pipeline
}  // namespace mvs2
