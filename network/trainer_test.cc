// network::Trainer: options, schedule, a few steps that lower the loss and the depth error, exact resume,
// export to a checkpoint that DepthInference loads.
#include <cmath>
#include <fstream>

#include <gtest/gtest.h>
#include <torch/torch.h>

#include "core/error.h"
#include "core/file_io.h"
#include "network/adaptation.h"
#include "network/checkpoint.h"
#include "network/depth_inference.h"
#include "network/testing_scene.h"
#include "network/training.h"
#include "tests/test_util.h"

namespace mvs2 {
namespace network {
namespace {

TrainerOptions TinyOptions() {
  TrainerOptions o;
  o.network.num_depths = 16;
  o.network.base_channels = 4;
  o.network.feature_channels = 8;
  o.network.guidance_channels = 8;
  o.network.regularizer_channels = 4;
  o.network.spn_iterations = 2;
  o.learning_rate = 1e-3;
  o.lr_decay_every = 1000;
  o.num_threads = 1;
  o.seed = 5;
  return o;
}

// Three views of a slanted textured plane, 64x48, with exact depth as ground truth.
TrainingGroup PlaneGroup() {
  const test::SyntheticScene scene = test::SlantedPlaneScene();
  const auto cameras = test::CameraRow(3, 64, 48, 1.2);
  TrainingGroup group;
  for (int k = 0; k < 3; ++k) {
    const test::SyntheticView v =
        test::RenderView(scene, cameras[k].first, cameras[k].second, "v" + std::to_string(k), 3, 8);
    TrainingView view;
    view.name = v.view.name;
    view.camera = v.view.camera;
    view.pose = v.view.pose;
    view.depth_min = 3;
    view.depth_max = 8;
    view.image = ColourMap(64, 48);
    const torch::Tensor image = v.image.contiguous();
    std::copy(image.data_ptr<float>(), image.data_ptr<float>() + image.numel(), view.image.data().begin());
    view.gt_depth = v.depth;
    group.views.push_back(view);
  }
  return group;
}

TEST(TrainerOptionsTest, TextRoundTripAndChecks) {
  TrainerOptions o = TinyOptions();
  o.loss.use_brightness_consistency = false;
  o.learning_rate = 1.0 / 3.0;
  const TrainerOptions back = TrainerOptions::FromText(o.ToText());
  EXPECT_EQ(back.ToText(), o.ToText());
  EXPECT_EQ(back.learning_rate, o.learning_rate);  // exact, not rounded
  EXPECT_FALSE(back.loss.use_brightness_consistency);

  o.lr_decay_every = 0;
  try {
    o.Check();
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("lr_decay_every"), std::string::npos) << e.what();
  }
  EXPECT_THROW(TrainerOptions::FromText(TinyOptions().ToText() + "bogus=1\n"), Error);
}

TEST(TrainerOptionsTest, LearningRateScheduleDecaysEveryTwoEpochsAfterTheFirstTwo) {
  TrainerOptions o;
  o.learning_rate = 2e-4;
  o.lr_decay = 0.9;
  o.lr_decay_every = 100;  // 2 epochs of 50 groups
  EXPECT_DOUBLE_EQ(LearningRateAt(o, 0), 2e-4);
  EXPECT_DOUBLE_EQ(LearningRateAt(o, 199), 2e-4);
  EXPECT_DOUBLE_EQ(LearningRateAt(o, 200), 2e-4 * 0.9);
  EXPECT_DOUBLE_EQ(LearningRateAt(o, 450), 2e-4 * 0.9 * 0.9 * 0.9);
}

TEST(TrainerOptionsTest, TrainingSizeKeepsTheCoarsestLevelAboveOneVoxel) {
  NetworkOptions o;
  o.num_depths = 16;
  EXPECT_NO_THROW(CheckTrainingSize(o, 64, 48));
  EXPECT_NO_THROW(CheckTrainingSize(o, 36, 36));
  EXPECT_THROW(CheckTrainingSize(o, 32, 48), Error);  // w = 8 -> coarsest 1
  o.num_depths = 8;
  EXPECT_THROW(CheckTrainingSize(o, 64, 48), Error);
}

TEST(TrainerTest, StepsLowerTheLossAndTheValidationError) {
  const TrainingGroup group = PlaneGroup();
  Trainer trainer(TinyOptions());
  const ValidationResult before = trainer.Validate({group});
  std::vector<double> losses;
  for (int step = 0; step < 25; ++step) {
    const LossValues values = trainer.Step(group);
    ASSERT_EQ(values[0].first, "total");
    double sum = 0.0;
    for (size_t k = 1; k < values.size(); ++k) sum += values[k].second;
    EXPECT_NEAR(values[0].second, sum, 1e-4 * std::abs(sum));
    losses.push_back(values[0].second);
  }
  const ValidationResult after = trainer.Validate({group});
  const double first = (losses[0] + losses[1] + losses[2]) / 3, last = (losses[22] + losses[23] + losses[24]) / 3;
  std::cout << "loss " << first << " -> " << last << ", Abs Rel " << before.abs_rel << " -> " << after.abs_rel
            << ", delta<1.25 " << before.delta_125 << " -> " << after.delta_125 << std::endl;
  EXPECT_LT(last, 0.9 * first);
  EXPECT_LT(after.abs_rel, before.abs_rel);
  EXPECT_EQ(trainer.iteration(), 25);
  EXPECT_EQ(trainer.loss_history().size(), 25u);
  EXPECT_EQ(trainer.validation_history().size(), 2u);
  EXPECT_EQ(after.num_pixels, 3 * 64 * 48);
}

// Every parameter and buffer of a checkpoint file, by name.
std::map<std::string, torch::Tensor> Weights(const std::string& path) {
  std::map<std::string, torch::Tensor> weights;
  for (const auto& item : ReadCheckpointFile(path).tensors) weights[item.first] = item.second;
  return weights;
}

TEST(TrainerTest, ResumeContinuesBitIdentically) {
  mvs2::test::TempDir dir;
  const TrainingGroup group = PlaneGroup();
  Trainer uninterrupted(TinyOptions());
  for (int step = 0; step < 3; ++step) uninterrupted.Step(group);
  uninterrupted.Validate({group});
  uninterrupted.SaveState(dir / "run.state");
  const LossValues next = uninterrupted.Step(group);
  const LossValues after_next = uninterrupted.Step(group);
  uninterrupted.ExportCheckpoint(dir / "a.pt");

  std::unique_ptr<Trainer> resumed = Trainer::Resume(dir / "run.state");
  EXPECT_EQ(resumed->iteration(), 3);
  EXPECT_EQ(resumed->options().ToText(), TinyOptions().ToText());
  ASSERT_EQ(resumed->loss_history().size(), 3u);
  EXPECT_EQ(resumed->loss_history()[2].losses, uninterrupted.loss_history()[2].losses);
  ASSERT_EQ(resumed->validation_history().size(), 1u);
  EXPECT_EQ(resumed->validation_history()[0].abs_rel, uninterrupted.validation_history()[0].abs_rel);
  EXPECT_EQ(resumed->Step(group), next);  // bit-identical losses: same weights, BN statistics, RMSprop state
  EXPECT_EQ(resumed->Step(group), after_next);
  resumed->ExportCheckpoint(dir / "b.pt");
  const auto a = Weights(dir / "a.pt"), b = Weights(dir / "b.pt");
  ASSERT_EQ(a.size(), b.size());
  for (const auto& item : a) EXPECT_TRUE(torch::equal(item.second, b.at(item.first))) << item.first;

  // The seed alone decides a run: a second uninterrupted run of 5 steps has the same weights.
  Trainer again(TinyOptions());
  for (int step = 0; step < 5; ++step) again.Step(group);
  again.ExportCheckpoint(dir / "c.pt");
  const auto c = Weights(dir / "c.pt");
  for (const auto& item : a) EXPECT_TRUE(torch::equal(item.second, c.at(item.first))) << item.first;
}

TEST(TrainerTest, BadStateFilesAreOneLineErrors) {
  mvs2::test::TempDir dir;
  EXPECT_THROW(Trainer::Resume(dir / "missing.state"), Error);
  {
    std::ofstream out(dir / "junk.state");
    out << "not a state";
  }
  try {
    Trainer::Resume(dir / "junk.state");
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("junk.state"), std::string::npos) << e.what();
  }
  // A network checkpoint is not a state.
  Trainer trainer(TinyOptions());
  trainer.ExportCheckpoint(dir / "model.pt");
  EXPECT_THROW(Trainer::Resume(dir / "model.pt"), Error);
}

TEST(TrainerTest, ExportedCheckpointRunsInDepthInference) {
  mvs2::test::TempDir dir;
  const TrainingGroup group = PlaneGroup();
  Trainer trainer(TinyOptions());
  trainer.Step(group);
  trainer.ExportCheckpoint(dir / "model.pt");
  DepthInferenceOptions options;
  options.checkpoint_path = dir / "model.pt";
  options.num_threads = 1;
  DepthInference inference(options);
  EXPECT_EQ(inference.network_options(), TinyOptions().network);
  std::vector<View> views;
  std::vector<RgbImage> images;
  for (const TrainingView& v : group.views) {
    View view;
    view.name = v.name;
    view.camera = v.camera;
    view.pose = v.pose;
    view.depth_min = v.depth_min;
    view.depth_max = v.depth_max;
    views.push_back(view);
    RgbImage rgb(64, 48);
    for (int r = 0; r < 48; ++r)
      for (int c = 0; c < 64; ++c)
        for (int ch = 0; ch < 3; ++ch)
          rgb.at(r, c, ch) = static_cast<uint8_t>(std::lround(255.0f * v.image.at(r, c, ch)));
    images.push_back(rgb);
  }
  const std::vector<ViewDepth> depths = inference.Run(views, images);
  ASSERT_EQ(depths.size(), 3u);
  EXPECT_EQ(depths[0].depth.width(), 64);
  EXPECT_EQ(depths[0].depth.height(), 48);
}

TEST(TrainerTest, ValidationNeedsGroundTruth) {
  TrainingGroup group = PlaneGroup();
  group.views[1].gt_depth = DepthMap();
  Trainer trainer(TinyOptions());
  try {
    trainer.Validate({group});
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("'v1' has no ground-truth depth"), std::string::npos) << e.what();
  }
}

TEST(AdaptationTest, FineTuningOnTheSceneLowersItsLossAndWritesALoadableCheckpoint) {
  mvs2::test::TempDir dir;
  const TrainingGroup group = PlaneGroup();
  Trainer trainer(TinyOptions());
  trainer.ExportCheckpoint(dir / "base.pt");
  const std::string base_bytes = ReadFile(dir / "base.pt");
  std::vector<View> views;
  std::vector<RgbImage> images;
  for (size_t k = 0; k < group.views.size(); ++k) {
    const TrainingView& v = group.views[k];
    View view;
    view.name = v.name;
    view.camera = v.camera;
    view.pose = v.pose;
    view.depth_min = v.depth_min;
    view.depth_max = v.depth_max;
    for (size_t j = 0; j < group.views.size(); ++j)
      if (j != k) view.neighbors.push_back(static_cast<int>(j));
    views.push_back(view);
    RgbImage rgb(v.image.width(), v.image.height());
    for (int r = 0; r < rgb.height(); ++r)
      for (int c = 0; c < rgb.width(); ++c)
        for (int ch = 0; ch < 3; ++ch)
          rgb.at(r, c, ch) = static_cast<uint8_t>(std::lround(255.0f * v.image.at(r, c, ch)));
    images.push_back(rgb);
  }
  AdaptationOptions options;
  options.iterations = 15;
  options.learning_rate = 1e-3;
  options.num_threads = 1;
  const AdaptationReport report = AdaptModel(dir / "base.pt", views, images, options, dir / "adapted.pt");
  ASSERT_EQ(report.losses.size(), 15u);
  const double first = report.losses.front()[0].second, last = report.losses.back()[0].second;
  std::cout << "adaptation: loss " << first << " -> " << last << " in " << report.seconds << " s" << std::endl;
  EXPECT_LT(last, 0.8 * first);
  EXPECT_EQ(ReadFile(dir / "base.pt"), base_bytes);  // the input is untouched
  MVS2Net adapted = LoadCheckpoint(dir / "adapted.pt");
  EXPECT_EQ(adapted->options(), TinyOptions().network);

  views[0].neighbors = {1};
  views[1].neighbors = {};
  views[2].neighbors = {0};
  EXPECT_THROW(AdaptModel(dir / "base.pt", views, images, options, dir / "x.pt"), Error);
}

}  // namespace
}  // namespace network
}  // namespace mvs2
