// Test-time adaptation: a short unsupervised fine-tuning of a trained checkpoint on the scene it is about to
// reconstruct (its own views, no ground truth), with the training losses. Torch-free API for pipelines/ (e.g.
// `mvs2 patch_match_stereo --adapt_iters K`).
//
// Cheap by design: crops at the inference resolution (160x128 by default, the training crop, so BatchNorm
// sees the statistics it was trained with), a constant small learning rate, and K of about 20-100 steps; at
// 160x128, D = 48 one step costs what one training iteration does (about 2.5 s on 2 busy CPU cores), so
// K = 40 adds under 2 minutes to a scene.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "core/image.h"
#include "core/view.h"
#include "network/loss_options.h"
#include "network/training.h"

namespace mvs2 {
namespace network {

struct AdaptationOptions {
  // Optimiser steps (K), each on one group: a reference view and its best num_views - 1 neighbours.
  int iterations = 40;
  // Crop of every view of a group, clipped to the images (multiples of 4; see CheckTrainingSize).
  int crop_width = 160;
  int crop_height = 128;
  // RMSprop at a constant rate, lower than training's 2e-4: the weights should move towards the scene, not
  // forget what they learned.
  double learning_rate = 5e-5;
  LossOptions loss;
  std::string device = "cpu";
  int num_threads = -1;
  // Draws the references and crops.
  uint64_t seed = 1;

  void Check() const;
};

struct AdaptationReport {
  int iterations = 0;
  double seconds = 0.0;
  std::vector<LossValues> losses;  // per step
};

// Loads `checkpoint_path`, fine-tunes a copy of its model on `views` (pinhole cameras of images[k]'s size,
// depth ranges, neighbours; views with fewer than num_views - 1 neighbours are only sources) and writes the
// adapted weights to `output_path` as a network/checkpoint.h checkpoint with the same NetworkOptions. The
// input checkpoint is not modified. Throws naming the view or the file on bad input.
AdaptationReport AdaptModel(const std::string& checkpoint_path, const std::vector<View>& views,
                            const std::vector<RgbImage>& images, const AdaptationOptions& options,
                            const std::string& output_path);

}  // namespace network
}  // namespace mvs2
