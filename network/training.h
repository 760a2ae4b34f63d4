// Unsupervised training of the MVS2 network (paper section 3.3 / 4.1): a Trainer that steps RMSprop on view
// groups, saves and resumes its complete state, validates against ground-truth depth and exports the strict
// checkpoint that DepthInference loads. Torch-free: pipelines/ and tests drive it with core types.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "core/camera.h"
#include "core/map.h"
#include "core/pose.h"
#include "network/loss_options.h"
#include "network/network_options.h"

namespace mvs2 {
namespace network {

// RGB in [0, 1], planar (FloatMap's layout): the float form lets crops, rescaling and colour jitter happen
// without re-quantising to 8 bits.
using ColourMap = FloatMap<3>;

// One view of a training or validation group, already cropped and scaled to the network's input.
struct TrainingView {
  std::string name;
  Camera camera;  // pinhole, of the image's size, image pixel convention (core/camera.h)
  Pose pose;      // world to camera
  double depth_min = 0.0;
  double depth_max = 0.0;
  ColourMap image;
  // Ground-truth z-depth in core's map convention (core/depth_geometry.h), 0 = unknown; empty when none.
  DepthMap gt_depth;
};

// N views of one size; each is the reference once (the network is symmetric).
struct TrainingGroup {
  std::vector<TrainingView> views;
  // Checks sizes, cameras, depth ranges and ground truth sizes; throws naming `what` and the view.
  void Check(const std::string& what) const;
};

struct TrainerOptions {
  NetworkOptions network;
  // The paper's unsupervised losses (network/losses.h): terms, weights, occlusion masks.
  LossOptions loss;
  // RMSprop (the paper's optimiser): learning rate, smoothing constant, epsilon.
  double learning_rate = 2e-4;
  double rmsprop_alpha = 0.99;
  double rmsprop_eps = 1e-8;
  // The paper keeps 2e-4 for 2 epochs, then multiplies it by 0.9 every 2 epochs. Iteration-based equivalent:
  // lr(k) = learning_rate * lr_decay ^ max(0, floor(k / lr_decay_every) - 1), with lr_decay_every = the
  // iterations of 2 epochs. An epoch is one group per training view (each view the reference of a group once),
  // so a caller sets lr_decay_every = 2 * (training views); it must be positive.
  double lr_decay = 0.9;
  int64_t lr_decay_every = 1000;
  // Gradient-norm clip (stability on tiny crops); <= 0 disables.
  double grad_clip_norm = 10.0;
  // "cpu", "cuda" or "cuda:K"; LibTorch threads (-1 = all cores); torch's seed for the initial weights.
  std::string device = "cpu";
  int num_threads = -1;
  uint64_t seed = 1;

  // Throws naming the bad field and its value (network options included).
  void Check() const;
  // "key=value" lines (network and loss options prefixed "network." and "loss."); FromText is strict and checks the result.
  std::string ToText() const;
  static TrainerOptions FromText(const std::string& text);
};

// The learning rate at iteration `iteration` (0-based) under the schedule above.
double LearningRateAt(const TrainerOptions& options, int64_t iteration);

// Loss values of one step: "total" first, then each enabled term (weighted) in ComputeUnsupervisedLoss's order.
using LossValues = std::vector<std::pair<std::string, double>>;

struct LossRecord {
  int64_t iteration = 0;  // the step's iteration (0-based)
  double learning_rate = 0.0;
  double seconds = 0.0;   // wall time of the step
  // Its parts (not kept by SaveState): network forward, loss forward, backward + optimiser update.
  double forward_seconds = 0.0, loss_seconds = 0.0, backward_seconds = 0.0;
  LossValues losses;
};

// Depth error of a validation pass, pooled over every valid ground-truth pixel of every view.
struct ValidationResult {
  int64_t iteration = 0;  // iterations done when it ran
  double abs_rel = 0.0;   // mean |d - gt| / gt
  double delta_125 = 0.0; // fraction with max(d / gt, gt / d) < 1.25
  int64_t num_pixels = 0;
  int num_groups = 0;
  double seconds = 0.0;
};

// Whether the crop size and D keep the 3D U-Net's coarsest level (1/8 of D, h and w, h = H / kNetworkStride)
// at least 2 voxels along every axis: BatchNorm in training mode over a single voxel has no variance. Throws
// naming the sizes otherwise.
void CheckTrainingSize(const NetworkOptions& options, int width, int height);

class Trainer {
 public:
  // A fresh model (weights from options.seed) and optimiser at iteration 0.
  explicit Trainer(const TrainerOptions& options);
  ~Trainer();
  Trainer(const Trainer&) = delete;
  Trainer& operator=(const Trainer&) = delete;

  // Restores a SaveState file: weights, options, optimiser state, iteration, torch's RNG state and the loss
  // and validation history, so that the next Step gives what the uninterrupted run's would have. `device` and
  // `num_threads` override the saved ones (they do not change the maths). Throws naming the file.
  static std::unique_ptr<Trainer> Resume(const std::string& state_path, const std::string& device = "",
                                         int num_threads = 0);
  // The options stored in a state file (to check that it matches before resuming).
  static TrainerOptions ReadStateOptions(const std::string& state_path);

  // One optimiser step on a group (forward of every view as reference, loss, backward, RMSprop update).
  LossValues Step(const TrainingGroup& group);
  // Eval mode, no gradients; groups whose views have no gt_depth are an error. The result is appended to
  // validation_history().
  ValidationResult Validate(const std::vector<TrainingGroup>& groups);

  // Atomic write of everything Resume needs.
  void SaveState(const std::string& path) const;
  // A network/checkpoint.h checkpoint of the current weights.
  void ExportCheckpoint(const std::string& path) const;
  // Replaces the weights with a checkpoint's (strict; its NetworkOptions must equal this trainer's).
  void LoadWeights(const std::string& checkpoint_path);

  int64_t iteration() const;
  const TrainerOptions& options() const;
  const std::vector<LossRecord>& loss_history() const;
  const std::vector<ValidationResult>& validation_history() const;

 private:
  Trainer();
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace network
}  // namespace mvs2
