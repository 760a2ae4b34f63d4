// network::Trainer: options, schedule, a few steps that lower the loss and the depth error, exact resume,
// export to a checkpoint that DepthInference loads.
#include <cmath>
#include <cstdint>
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

// Issue #17: the counts of a state file's options are integers in range, and a bad one is an mvs2::Error
// naming the key (a bad seed was a bare std::invalid_argument, a huge count an undefined cast).
TEST(TrainerOptionsTest, CountsInTheTextAreBounded) {
  const std::string text = TinyOptions().ToText();
  auto with = [&](const std::string& key, const std::string& value) {
    std::string edited = text;
    const size_t at = edited.find("\n" + key + "=") + 1;
    edited.replace(at, edited.find('\n', at) - at, key + "=" + value);
    return edited;
  };
  const std::vector<std::pair<std::string, std::string>> bad = {
      {"seed", "abc"},          {"seed", "-3"},           {"seed", "99999999999999999999999"},
      {"lr_decay_every", "1e300"}, {"lr_decay_every", "2.5"}, {"num_threads", "1e12"}, {"num_threads", "-7"}};
  for (const auto& [key, value] : bad) {
    try {
      TrainerOptions::FromText(with(key, value));
      ADD_FAILURE() << key << "=" << value << ": no error";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("'" + key + "'"), std::string::npos) << e.what();
    } catch (const std::exception& e) {
      ADD_FAILURE() << key << "=" << value << ": not an mvs2::Error: " << e.what();
    }
  }
  EXPECT_EQ(TrainerOptions::FromText(with("seed", "18446744073709551615")).seed, 18446744073709551615ull);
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

// CRC-32 of a zip entry (the torch archives' .pkl records are stored, not compressed).
uint32_t Crc32(const std::string& data) {
  uint32_t crc = 0xFFFFFFFFu;
  for (const char ch : data) {
    crc ^= static_cast<uint8_t>(ch);
    for (int k = 0; k < 8; ++k) crc = (crc >> 1) ^ (0xEDB88320u & (0u - (crc & 1u)));
  }
  return ~crc;
}

uint32_t Le32At(const std::string& d, size_t pos) {
  uint32_t v = 0;
  for (int k = 3; k >= 0; --k) v = v << 8 | static_cast<uint8_t>(d[pos + k]);
  return v;
}

void PutLe32(std::string* d, size_t pos, uint32_t v) {
  for (int k = 0; k < 4; ++k) (*d)[pos + k] = static_cast<char>(v >> (8 * k));
}

// A state file as another machine would write it: every tensor's pickled location "cpu" becomes "xpu", a
// device this build does not have (same length, so the zip's offsets stay; the CRCs are recomputed). Returns
// how many locations were changed.
int MoveStateToAnotherDevice(const std::string& from, const std::string& to) {
  std::string zip = ReadFile(from);
  const size_t eocd = zip.rfind(std::string("PK\x05\x06", 4));
  EXPECT_NE(eocd, std::string::npos);
  const size_t entries = static_cast<uint8_t>(zip[eocd + 10]) | static_cast<uint8_t>(zip[eocd + 11]) << 8;
  size_t cd = Le32At(zip, eocd + 16);
  const std::string from_location("X\x03\x00\x00\x00" "cpu", 8), to_location("X\x03\x00\x00\x00" "xpu", 8);
  int changed = 0;
  for (size_t i = 0; i < entries; ++i) {
    EXPECT_EQ(Le32At(zip, cd), 0x02014b50u);
    const size_t size = Le32At(zip, cd + 20);
    const size_t name_length = static_cast<uint8_t>(zip[cd + 28]) | static_cast<uint8_t>(zip[cd + 29]) << 8;
    const size_t extra_length = static_cast<uint8_t>(zip[cd + 30]) | static_cast<uint8_t>(zip[cd + 31]) << 8;
    const size_t comment_length = static_cast<uint8_t>(zip[cd + 32]) | static_cast<uint8_t>(zip[cd + 33]) << 8;
    const std::string name = zip.substr(cd + 46, name_length);
    const size_t local = Le32At(zip, cd + 42);
    const size_t local_name = static_cast<uint8_t>(zip[local + 26]) | static_cast<uint8_t>(zip[local + 27]) << 8;
    const size_t local_extra = static_cast<uint8_t>(zip[local + 28]) | static_cast<uint8_t>(zip[local + 29]) << 8;
    const size_t data = local + 30 + local_name + local_extra;
    if (name.size() > 4 && name.compare(name.size() - 4, 4, ".pkl") == 0) {
      std::string record = zip.substr(data, size);
      for (size_t at = record.find(from_location); at != std::string::npos; at = record.find(from_location, at)) {
        record.replace(at, to_location.size(), to_location);
        ++changed;
      }
      zip.replace(data, size, record);
      PutLe32(&zip, cd + 16, Crc32(record));
      PutLe32(&zip, local + 14, Crc32(record));
    }
    cd += 46 + name_length + extra_length + comment_length;
  }
  WriteTextFileAtomic(to, zip);
  return changed;
}

// Issue #17: a state resumes on the device asked for, whatever device its tensors were saved from (a state of a
// CUDA run resumes on a CPU-only machine and the other way round). No GPU here: the "other device" is a
// relabelled location; the CUDA side itself is not exercised.
TEST(TrainerTest, StateSavedOnAnotherDeviceResumesOnTheOneAskedFor) {
  mvs2::test::TempDir dir;
  const TrainingGroup group = PlaneGroup();
  Trainer trainer(TinyOptions());
  trainer.Step(group);  // RMSprop's state exists after the first step
  trainer.SaveState(dir / "here.state");
  const LossValues next = trainer.Step(group);
  ASSERT_GE(MoveStateToAnotherDevice(dir / "here.state", dir / "elsewhere.state"), 1);  // pickled once, memoized
  // The relabelled file really names another device: LibTorch refuses it without a map location.
  torch::serialize::InputArchive plain;
  EXPECT_THROW(plain.load_from(dir / "elsewhere.state"), c10::Error);

  std::unique_ptr<Trainer> resumed = Trainer::Resume(dir / "elsewhere.state", "cpu");
  EXPECT_EQ(resumed->iteration(), 1);
  EXPECT_EQ(resumed->Step(group), next);  // the same weights, BN statistics and RMSprop state
  // Without an override the saved options' device ("cpu" here) is the one asked for.
  EXPECT_EQ(Trainer::Resume(dir / "elsewhere.state")->Step(group), next);
  EXPECT_EQ(Trainer::ReadStateOptions(dir / "elsewhere.state").ToText(), TinyOptions().ToText());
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
