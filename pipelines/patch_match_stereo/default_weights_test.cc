// The committed default weights (issue 7): models/mvs2_default.pt, found by network::DefaultWeightsPath(),
// loads strictly and, on a small scene rendered here with a seed the training never used, gives depth that an
// untrained model of the same architecture does not. Both sides of the threshold are checked, so the test
// fails when the shipped file is an untrained or broken model as well as when it is missing.

#include <filesystem>
#include <iostream>

#include <gtest/gtest.h>
#include <torch/torch.h>

#include "core/error.h"
#include "network/checkpoint.h"
#include "network/default_weights.h"
#include "network/network_options.h"
#include "network/training.h"
#include "pipelines/eval/depth.h"
#include "pipelines/patch_match_stereo/patch_match_stereo.h"
#include "pipelines/synth/render.h"
#include "pipelines/synth/writer.h"
#include "tests/test_util.h"

namespace fs = std::filesystem;

namespace mvs2 {
namespace {

// Abs Rel of the raw depth on the scene below, measured 2026-12-13 (2 sources per view, D = 48): untrained
// models of the default architecture 0.598-0.599 (seeds 1-6), the best constant depth per view chosen with
// the ground truth 0.31, the plane sweep of network/plane_sweep.h 0.11. The partially trained default weights
// of that day (iterations 313, 497, 955, 1108 of scripts/train_default.sh's 30000) gave 0.60, 0.61, 0.57, 0.55,
// close to an untrained model's: nearly constant depth (std 0.35 against the ground truth's 3.5 at 497); the
// run then left that plateau between iterations 1100 and 1550 (0.112 at about 1550). The threshold asks for depth no constant can give, with a factor 2.4 to the untrained models; a model that
// beats the plane sweep, as issue 7 asks of the shipped one, passes with a factor 2.
constexpr double kAbsRelThreshold = 0.25;

// The shipped weights, or a failure that says how to make them.
std::string WeightsOrFail() {
  try {
    return network::DefaultWeightsPath();
  } catch (const Error& e) {
    ADD_FAILURE() << e.what()
                  << "\nThe default weights are produced by scripts/train_default.sh "
                  << "(the shipped ones took about 1 h 15 min on 2 CPU cores; "
                  << "see docs/training/README.md), or set MVS2_WEIGHTS to a trained checkpoint.";
    return "";
  }
}

// Renders a small held-out scene (seed 301; scripts/train_default.sh uses 11-21 and 101-102) into `dir`.
void RenderHeldOutScene(const std::string& dir) {
  synth::SynthOptions options;
  options.scene = "objects";
  // Forward motion: small baselines, every view has neighbours under the default view selection.
  options.path = "forward";
  options.seed = 301;
  options.num_views = 8;
  options.width = 192;
  options.height = 144;
  options.supersample = 2;
  options.num_gt_points = 1000;
  options.num_threads = 2;
  options.verbose = false;
  synth::WriteSynthScene(synth::RenderScene(options), dir);
}

// Raw (photometric) network depth of every view of the scene in `dir`, scored against its gt/depth.
eval::DepthMetrics DepthError(const std::string& dir, const std::string& weights) {
  fs::remove_all(fs::path(dir) / "stereo");
  PatchMatchStereoOptions options;
  options.workspace_path = dir;
  options.weights = weights;
  options.geom_consistency = false;
  options.num_views = 2;
  options.num_threads = 2;
  options.verbose = false;
  RunPatchMatchStereo(options);
  eval::DepthEvalOptions eval_options;
  eval_options.type = "photometric";
  return eval::EvaluateDepth(dir, dir, eval_options).overall;
}

TEST(DefaultWeightsTest, LoadsStrictlyAndBeatsAnUntrainedModel) {
  const std::string weights = WeightsOrFail();
  if (weights.empty()) return;

  // Strict load: every tensor of the file is a parameter or buffer of the model it describes, and back.
  const network::CheckpointContents contents = network::ReadCheckpointFile(weights);
  const network::NetworkOptions options = network::NetworkOptions::FromText(contents.options_text);
  network::MVS2Net model = network::LoadCheckpoint(weights);
  EXPECT_EQ(network::NamedTensors(*model).size(), contents.tensors.size());
  EXPECT_EQ(model->options(), options);

  test::TempDir dir;
  const std::string scene = dir / "scene";
  RenderHeldOutScene(scene);
  const eval::DepthMetrics trained = DepthError(scene, weights);

  network::TrainerOptions untrained_options;
  untrained_options.network = options;
  untrained_options.seed = 3;
  untrained_options.num_threads = 2;
  const std::string untrained = dir / "untrained.pt";
  network::Trainer(untrained_options).ExportCheckpoint(untrained);
  const eval::DepthMetrics fresh = DepthError(scene, untrained);

  std::cout << "default weights " << weights << ": Abs Rel " << trained.abs_rel << ", delta<1.25 " << trained.delta1
            << "; untrained (seed 3): Abs Rel " << fresh.abs_rel << ", delta<1.25 " << fresh.delta1
            << "; threshold " << kAbsRelThreshold << std::endl;
  EXPECT_GT(trained.num_valid, 100000u);
  EXPECT_LT(trained.abs_rel, kAbsRelThreshold) << "the default weights " << weights << " do not give usable depth";
  EXPECT_GT(fresh.abs_rel, kAbsRelThreshold) << "an untrained model passes the threshold: the test cannot tell";
}

}  // namespace
}  // namespace mvs2
