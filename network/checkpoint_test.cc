#include "network/checkpoint.h"

#include <fstream>
#include <functional>

#include <gtest/gtest.h>
#include <torch/torch.h>

#include "core/error.h"
#include "core/file_io.h"
#include "network/testing_scene.h"
#include "tests/test_util.h"

namespace mvs2 {
namespace network {
namespace {

NetworkOptions TinyOptions() {
  NetworkOptions options;
  options.num_depths = 16;
  options.base_channels = 2;
  options.feature_channels = 4;
  options.guidance_channels = 4;
  options.regularizer_channels = 2;
  options.spn_iterations = 2;
  return options;
}

void ExpectErrorContaining(const std::function<void()>& fn, const std::string& text) {
  try {
    fn();
    ADD_FAILURE() << "no error; expected one containing '" << text << "'";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(text), std::string::npos) << e.what();
  }
}

class CheckpointTest : public ::testing::Test {
 protected:
  void SetUp() override {
    torch::manual_seed(7);
    model_ = MVS2Net(TinyOptions());
    // One training-mode pass moves the BatchNorm statistics away from their defaults, so buffers are tested too.
    const auto cameras = test::CameraRow(2, 48, 32, 0.8);
    for (int k = 0; k < 2; ++k) {
      views_.push_back(test::RenderView(test::BoxScene(), cameras[k].first, cameras[k].second, "v", 3, 7));
    }
    model_->train();
    {
      torch::NoGradGuard no_grad;
      model_->forward(test::MakeInput(views_));
    }
    model_->eval();
    path_ = dir_ / "model.ckpt";
    SaveCheckpoint(path_, model_);
  }

  std::string Rewrite(const std::function<void(CheckpointContents*)>& edit) {
    CheckpointContents contents = ReadCheckpointFile(path_);
    edit(&contents);
    const std::string path = dir_ / "edited.ckpt";
    WriteCheckpointFile(path, contents);
    return path;
  }

  ::mvs2::test::TempDir dir_;
  MVS2Net model_{nullptr};
  std::vector<test::SyntheticView> views_;
  std::string path_;
};

TEST_F(CheckpointTest, RoundTripGivesBitIdenticalOutputs) {
  MVS2Net loaded = LoadCheckpoint(path_);
  EXPECT_EQ(loaded->options(), model_->options());
  torch::NoGradGuard no_grad;
  const NetworkInput input = test::MakeInput(views_);
  const NetworkOutput a = model_->forward(input);
  const NetworkOutput b = loaded->forward(input);
  EXPECT_TRUE(torch::equal(a.depth, b.depth));
  EXPECT_TRUE(torch::equal(a.confidence, b.confidence));
  // Into an existing model with the same options.
  torch::manual_seed(99);
  MVS2Net other(TinyOptions());
  other->eval();
  EXPECT_FALSE(torch::equal(other->forward(input).depth, a.depth));
  LoadWeights(path_, other);
  EXPECT_TRUE(torch::equal(other->forward(input).depth, a.depth));
}

TEST_F(CheckpointTest, MissingParameterIsNamed) {
  std::string removed;
  const std::string path = Rewrite([&](CheckpointContents* c) {
    removed = c->tensors[3].first;
    c->tensors.erase(c->tensors.begin() + 3);
  });
  ExpectErrorContaining([&] { LoadCheckpoint(path); }, "missing parameter '" + removed + "'");
}

TEST_F(CheckpointTest, UnexpectedParameterIsNamed) {
  const std::string path =
      Rewrite([](CheckpointContents* c) { c->tensors.emplace_back("extra.weight", torch::zeros({2})); });
  ExpectErrorContaining([&] { LoadCheckpoint(path); }, "unexpected parameter 'extra.weight'");
}

TEST_F(CheckpointTest, ShapeMismatchIsNamed) {
  std::string name;
  const std::string path = Rewrite([&](CheckpointContents* c) {
    name = c->tensors[0].first;
    c->tensors[0].second = torch::zeros({c->tensors[0].second.numel() + 1});
  });
  ExpectErrorContaining([&] { LoadCheckpoint(path); }, "parameter '" + name + "' is [");
}

TEST_F(CheckpointTest, WrongVersionIsAnError) {
  const std::string path = Rewrite([](CheckpointContents* c) { c->version = kCheckpointVersion + 1; });
  ExpectErrorContaining([&] { LoadCheckpoint(path); }, "format version 2");
}

TEST_F(CheckpointTest, BadOptionsAreAnError) {
  const std::string path = Rewrite([](CheckpointContents* c) { c->options_text += "colour=3\n"; });
  ExpectErrorContaining([&] { LoadCheckpoint(path); }, "unknown key 'colour'");
}

// Issue #17: a checkpoint's options build the model, so they are bounded (and checked against the tensors in
// the file) before anything is allocated; a huge channel count used to reach LibTorch's allocator.
TEST_F(CheckpointTest, OptionsAreBoundedBeforeTheModelIsBuilt) {
  auto with = [&](const std::string& key, const std::string& value) {
    return Rewrite([&](CheckpointContents* c) {
      const size_t at = c->options_text.find(key + "=");
      ASSERT_NE(at, std::string::npos);
      const size_t end = c->options_text.find('\n', at);
      c->options_text.replace(at, end - at, key + "=" + value);
    });
  };
  auto expect_one_line = [&](const std::string& path, const std::vector<std::string>& parts) {
    try {
      LoadCheckpoint(path);
      ADD_FAILURE() << "no error for " << path;
    } catch (const Error& e) {
      const std::string what = e.what();
      EXPECT_NE(what.find("checkpoint " + path), std::string::npos) << what;
      for (const std::string& part : parts) EXPECT_NE(what.find(part), std::string::npos) << what;
      EXPECT_EQ(what.find('\n'), std::string::npos) << what;
    }
  };
  // Out of the sane limits: channel counts that would ask for terabytes, loop counts and planes that would run
  // for ever at the first forward.
  for (const char* key : {"base_channels", "feature_channels", "guidance_channels", "regularizer_channels"}) {
    expect_one_line(with(key, "1000000"), {key, "1000000"});
  }
  expect_one_line(with("num_depths", "1000000000"), {"num_depths", "1000000000"});
  expect_one_line(with("spn_iterations", "1000000000"), {"spn_iterations", "1000000000"});
  expect_one_line(with("num_views", "100000"), {"num_views", "100000"});
  // Within the limits but not what the tensors in the file were made with: named before building.
  expect_one_line(with("base_channels", "200"), {"base_channels=200", "'features.conv0a.conv.weight'"});
  expect_one_line(with("regularizer_channels", "100"), {"regularizer_channels=100", "'regularizer.conv0"});
  expect_one_line(with("feature_channels", "64"), {"feature_channels=64", "'features.matching_head.weight'"});
  expect_one_line(with("guidance_channels", "64"), {"guidance_channels=64", "'features.guidance_a.conv.weight'"});
}

TEST_F(CheckpointTest, OptionsMustMatchAnExistingModel) {
  NetworkOptions options = TinyOptions();
  options.num_depths = 24;
  MVS2Net other(options);
  ExpectErrorContaining([&] { LoadWeights(path_, other); }, "was saved with options");
}

TEST_F(CheckpointTest, TruncatedCorruptAndForeignFilesAreErrors) {
  const std::string bytes = ReadFile(path_);
  const std::string truncated = dir_ / "truncated.ckpt";
  WriteTextFileAtomic(truncated, bytes.substr(0, bytes.size() / 2));
  ExpectErrorContaining([&] { LoadCheckpoint(truncated); }, "truncated");
  const std::string header_only = dir_ / "header.ckpt";
  WriteTextFileAtomic(header_only, bytes.substr(0, 10));
  ExpectErrorContaining([&] { LoadCheckpoint(header_only); }, "truncated");
  std::string flipped = bytes;
  flipped[bytes.size() / 2] = static_cast<char>(flipped[bytes.size() / 2] ^ 0x5a);
  const std::string corrupt = dir_ / "corrupt.ckpt";
  WriteTextFileAtomic(corrupt, flipped);
  ExpectErrorContaining([&] { LoadCheckpoint(corrupt); }, "corrupt");
  const std::string foreign = dir_ / "foreign.ckpt";
  WriteTextFileAtomic(foreign, "this is not a checkpoint at all, just text");
  ExpectErrorContaining([&] { LoadCheckpoint(foreign); }, "bad magic");
  ExpectErrorContaining([&] { LoadCheckpoint(dir_ / "absent.ckpt"); }, "absent.ckpt");
}

TEST_F(CheckpointTest, GarbagePayloadWithAValidHeaderIsAnError) {
  // A payload that passes the size and hash checks but is not a pickle: LibTorch's error is wrapped.
  const std::string bytes = ReadFile(path_);
  std::string garbage = bytes.substr(0, 12);  // magic + version
  const std::string payload(64, 'x');
  uint64_t size = payload.size();
  uint64_t hash = 1469598103934665603ull;
  for (const char ch : payload) {
    hash ^= static_cast<unsigned char>(ch);
    hash *= 1099511628211ull;
  }
  garbage.append(reinterpret_cast<const char*>(&size), sizeof(size));
  garbage.append(reinterpret_cast<const char*>(&hash), sizeof(hash));
  garbage += payload;
  const std::string path = dir_ / "garbage.ckpt";
  WriteTextFileAtomic(path, garbage);
  ExpectErrorContaining([&] { LoadCheckpoint(path); }, "cannot parse the payload");
}

}  // namespace
}  // namespace network
}  // namespace mvs2
