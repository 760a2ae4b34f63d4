#include "network/scene_inference.h"

#include <map>
#include <sstream>

#include <gtest/gtest.h>
#include <torch/torch.h>

#include "core/error.h"
#include "network/checkpoint.h"
#include "network/model.h"
#include "network/tensor_convert.h"
#include "network/testing_scene.h"
#include "tests/test_util.h"

namespace mvs2 {
namespace network {
namespace {

float MaxAbsDifference(const DepthMap& a, const DepthMap& b) {
  EXPECT_EQ(a.width(), b.width());
  EXPECT_EQ(a.height(), b.height());
  float worst = 0.0f;
  for (size_t p = 0; p < a.data().size() && p < b.data().size(); ++p)
    worst = std::max(worst, std::abs(a.data()[p] - b.data()[p]));
  return worst;
}

class SceneInferenceTest : public ::testing::Test {
 protected:
  void SetUp() override {
    torch::manual_seed(3);
    NetworkOptions options;
    options.num_depths = 12;
    options.base_channels = 2;
    options.feature_channels = 4;
    options.guidance_channels = 4;
    options.regularizer_channels = 2;
    options.spn_iterations = 2;
    model_ = MVS2Net(options);
    model_->eval();
    checkpoint_ = dir_ / "net.ckpt";
    SaveCheckpoint(checkpoint_, model_);
    // Five cameras in a row, 46x34 (not a multiple of the stride); neighbours: the nearest in the row.
    const auto cameras = test::CameraRow(5, 46, 34, 0.4);
    std::vector<View> views;
    for (int k = 0; k < 5; ++k) {
      test::SyntheticView v =
          test::RenderView(test::BoxScene(), cameras[k].first, cameras[k].second, "v" + std::to_string(k), 3, 7);
      images_.push_back(v.rgb);
      truth_.push_back(v.depth);
      views.push_back(v.view);
    }
    for (int k = 0; k < 5; ++k) {
      std::vector<int>& n = views[k].neighbors;
      for (int d = 1; d < 5; ++d) {
        if (k - d >= 0) n.push_back(k - d);
        if (k + d < 5) n.push_back(k + d);
      }
    }
    views_ = ViewSet(views);
    views_.Check();
  }

  SceneInferenceOptions Options() const {
    SceneInferenceOptions options;
    options.checkpoint_path = checkpoint_;
    options.num_threads = 1;
    options.num_views = 2;
    options.memory_budget_gb = 0;  // no limit unless a test sets one
    options.verbose = false;
    return options;
  }

  std::map<int, RawViewDepth> Predict(SceneInference* inference, int* loads = nullptr) {
    std::map<int, RawViewDepth> out;
    inference->PredictRaw(
        views_, {0, 1, 2, 3, 4},
        [&](int v) {
          if (loads != nullptr) ++*loads;
          return images_[v];
        },
        [&](int v, RawViewDepth&& r) { out[v] = std::move(r); });
    return out;
  }

  ::mvs2::test::TempDir dir_;
  MVS2Net model_{nullptr};
  std::string checkpoint_;
  ViewSet views_;
  std::vector<RgbImage> images_;
  std::vector<DepthMap> truth_;
};

TEST_F(SceneInferenceTest, OneReferenceMatchesTheGroupForward) {
  SceneInference inference(Options());
  const std::map<int, RawViewDepth> raw = Predict(&inference);
  ASSERT_EQ(raw.size(), 5u);
  // View 2 with its sources 1 and 3 as a group of three: the symmetric forward's first output.
  const std::vector<int> group = {2, 1, 3};
  NetworkInput input;
  std::vector<torch::Tensor> rgb, K, T;
  for (int v : group) {
    rgb.push_back(ImageTensor(images_[v]));
    K.push_back(MapConventionIntrinsics(views_[v].camera));
    T.push_back(PoseTensor(views_[v].pose));
  }
  input.images = torch::stack(rgb);
  input.K = torch::stack(K);
  input.world_to_cam = torch::stack(T);
  input.depth_min = torch::full({3}, 3.0f);
  input.depth_max = torch::full({3}, 7.0f);
  torch::NoGradGuard no_grad;
  const NetworkOutput out = model_->forward(input);
  const DepthMap expected = TensorToMap(out.depth[0][0]);
  const DepthMap expected_conf = TensorToMap(out.confidence[0][0]);
  EXPECT_EQ(raw.at(2).depth.width(), 46);
  EXPECT_EQ(raw.at(2).depth.height(), 34);
  EXPECT_LT(MaxAbsDifference(raw.at(2).depth, expected), 1e-4f);
  EXPECT_LT(MaxAbsDifference(raw.at(2).confidence, expected_conf), 1e-5f);
  for (float c : raw.at(2).confidence.data()) {
    ASSERT_GE(c, 0.0f);
    ASSERT_LE(c, 1.0f);
  }
}

TEST_F(SceneInferenceTest, TinyFeatureCacheGivesTheSameOutputAsABigOne) {
  SceneInferenceOptions options = Options();
  options.feature_cache_bytes = -1;  // no budget: unbounded
  SceneInference big(options);
  int big_loads = 0;
  const auto a = Predict(&big, &big_loads);
  options.feature_cache_bytes = 1;  // nothing fits: every use recomputes
  SceneInference tiny(options);
  int tiny_loads = 0;
  const auto b = Predict(&tiny, &tiny_loads);
  EXPECT_EQ(big.stats().feature_computations, 5);
  EXPECT_EQ(big_loads, 5);
  EXPECT_EQ(tiny.stats().feature_computations, 5 * 3);  // each reference and its two sources
  EXPECT_EQ(tiny_loads, 15);
  EXPECT_EQ(tiny.stats().feature_cache_peak_bytes, 0);
  for (int v = 0; v < 5; ++v) {
    EXPECT_EQ(MaxAbsDifference(a.at(v).depth, b.at(v).depth), 0.0f) << "view " << v;
    EXPECT_EQ(MaxAbsDifference(a.at(v).confidence, b.at(v).confidence), 0.0f) << "view " << v;
  }
}

TEST_F(SceneInferenceTest, ChunkedPlanesEqualUnchunked) {
  SceneInferenceOptions options = Options();
  SceneInference whole(options);
  const auto a = Predict(&whole);
  EXPECT_EQ(whole.stats().min_plane_chunk, 12);
  options.plane_chunk = 5;  // 5 + 5 + 2
  SceneInference chunked(options);
  const auto b = Predict(&chunked);
  EXPECT_EQ(chunked.stats().min_plane_chunk, 5);
  for (int v = 0; v < 5; ++v) {
    EXPECT_LT(MaxAbsDifference(a.at(v).depth, b.at(v).depth), 1e-5f) << "view " << v;
    EXPECT_LT(MaxAbsDifference(a.at(v).confidence, b.at(v).confidence), 1e-5f) << "view " << v;
  }
}

TEST_F(SceneInferenceTest, TheBudgetChoosesThePlaneChunk) {
  SceneInferenceOptions options = Options();
  SceneInference unlimited(options);
  EXPECT_EQ(unlimited.PlaneChunkFor(1600, 1200, 4), 12);
  options.memory_budget_gb = 0.05;
  options.feature_cache_bytes = 0;
  SceneInference limited(options);
  const int chunk = limited.PlaneChunkFor(1600, 1200, 4);
  EXPECT_LT(chunk, 12);
  EXPECT_GE(chunk, 1);
  EXPECT_LT(limited.EstimateReferenceBytes(1600, 1200, 4, chunk), limited.EstimateReferenceBytes(1600, 1200, 4, 12));
  // Small images fit whole.
  EXPECT_EQ(limited.PlaneChunkFor(46, 34, 2), 12);
}

TEST_F(SceneInferenceTest, GeometricFilterKeepsConsistentDepthAndFlagsAWrongNeighbour) {
  SceneInference inference(Options());
  // Exact depths: every pixel seen by a source with a depth there is consistent.
  std::vector<DepthMap> depths = truth_;
  std::map<int, GeometricViewDepth> exact;
  inference.FilterGeometric(views_, {2}, [&](int v) { return depths[v]; },
                            [&](int v, GeometricViewDepth&& g) { exact[v] = std::move(g); });
  ASSERT_EQ(exact.count(2), 1u);
  const DepthMap& d = truth_[2];
  size_t with_depth = 0, kept = 0, occluded = 0;
  for (size_t p = 0; p < d.data().size(); ++p) {
    if (d.data()[p] <= 0) {
      EXPECT_EQ(exact[2].occlusion.data()[p], 0.0f);
      continue;
    }
    ++with_depth;
    if (exact[2].depth.data()[p] > 0) {
      ++kept;
      EXPECT_EQ(exact[2].depth.data()[p], d.data()[p]);
      EXPECT_EQ(exact[2].occlusion.data()[p], 0.0f);
      EXPECT_GE(exact[2].consistent_views.data()[p], 1.0f);
    } else {
      ++occluded;
      EXPECT_EQ(exact[2].occlusion.data()[p], 1.0f);
    }
  }
  EXPECT_GT(kept, with_depth * 8 / 10) << kept << " of " << with_depth;
  // Which sources agreed, per pixel: one mask per source checked, summing to the count.
  ASSERT_EQ(exact[2].sources, (std::vector<int>{1, 3}));
  ASSERT_EQ(exact[2].consistent_with.size(), 2u);
  size_t with_both = 0;
  for (size_t p = 0; p < d.data().size(); ++p) {
    const int a = exact[2].consistent_with[0].data()[p], b = exact[2].consistent_with[1].data()[p];
    ASSERT_LE(a, 1);
    ASSERT_LE(b, 1);
    ASSERT_EQ(static_cast<float>(a + b), exact[2].consistent_views.data()[p]);
    with_both += a + b == 2 ? 1 : 0;
  }
  EXPECT_GT(with_both, 0u);
  EXPECT_LT(with_both, kept);
  // Asking for both sources keeps fewer pixels; asking for more than the reference has is capped (as COLMAP
  // caps filter_min_num_consistent); 0 keeps every pixel with depth.
  auto filter_with = [&](int min_consistent) {
    SceneInferenceOptions options = Options();
    options.consistency.min_consistent_views = min_consistent;
    SceneInference strict(options);
    GeometricViewDepth out;
    strict.FilterGeometric(views_, {2}, [&](int v) { return depths[v]; },
                           [&](int, GeometricViewDepth&& g) { out = std::move(g); });
    return out;
  };
  const GeometricViewDepth two = filter_with(2);
  EXPECT_EQ(two.depth.CountValid(), with_both);
  EXPECT_EQ(filter_with(5).depth.data(), two.depth.data());
  const GeometricViewDepth none = filter_with(0);
  EXPECT_EQ(none.depth.data(), d.data());
  for (float o : none.occlusion.data()) ASSERT_EQ(o, 0.0f);
  // Both sources 10% too far: nothing agrees any more.
  for (int s : {1, 3})
    for (float& z : depths[s].data()) z *= 1.1f;
  std::map<int, GeometricViewDepth> wrong;
  inference.FilterGeometric(views_, {2}, [&](int v) { return depths[v]; },
                            [&](int v, GeometricViewDepth&& g) { wrong[v] = std::move(g); });
  size_t wrong_kept = 0;
  for (float z : wrong[2].depth.data()) wrong_kept += z > 0 ? 1 : 0;
  EXPECT_LT(wrong_kept, with_depth / 50) << wrong_kept << " of " << with_depth;
  // Checked against further neighbours too (filter_views), the views 0 and 4, whose depths are still exact, keep
  // what they see; never against fewer than the sources.
  auto filter_against = [&](int filter_views) {
    SceneInferenceOptions options = Options();
    options.filter_views = filter_views;
    SceneInference wider(options);
    GeometricViewDepth out;
    wider.FilterGeometric(views_, {2}, [&](int v) { return depths[v]; },
                          [&](int, GeometricViewDepth&& g) { out = std::move(g); });
    return out;
  };
  const GeometricViewDepth all = filter_against(-1);
  EXPECT_EQ(all.sources, (std::vector<int>{1, 3, 0, 4}));
  EXPECT_GT(all.depth.CountValid(), with_depth * 7 / 10) << all.depth.CountValid() << " of " << with_depth;
  const GeometricViewDepth three = filter_against(3);
  EXPECT_EQ(three.sources, (std::vector<int>{1, 3, 0}));
  EXPECT_GT(three.depth.CountValid(), wrong_kept + with_depth / 4);
  EXPECT_LT(three.depth.CountValid(), all.depth.CountValid());
  EXPECT_EQ(filter_against(1).sources, (std::vector<int>{1, 3}));
  EXPECT_EQ(filter_against(1).depth.data(), wrong[2].depth.data());
  EXPECT_THROW(filter_against(-2), Error);
  // A neighbour without a map is left out; with none left, every pixel with depth fails.
  std::map<int, GeometricViewDepth> alone;
  inference.FilterGeometric(views_, {2}, [&](int v) { return v == 2 ? depths[v] : DepthMap(); },
                            [&](int v, GeometricViewDepth&& g) { alone[v] = std::move(g); });
  for (size_t p = 0; p < d.data().size(); ++p) {
    ASSERT_EQ(alone[2].depth.data()[p], 0.0f);
    ASSERT_EQ(alone[2].occlusion.data()[p], d.data()[p] > 0 ? 1.0f : 0.0f);
  }
  EXPECT_TRUE(alone[2].sources.empty());
  EXPECT_TRUE(alone[2].consistent_with.empty());
}

TEST_F(SceneInferenceTest, ProgressLinePerViewAndClearErrors) {
  SceneInferenceOptions options = Options();
  options.verbose = true;
  std::ostringstream log;
  options.log = &log;
  SceneInference inference(options);
  Predict(&inference);
  const std::string text = log.str();
  EXPECT_NE(text.find("[1/5]"), std::string::npos) << text;
  EXPECT_NE(text.find("[5/5]"), std::string::npos) << text;
  EXPECT_NE(text.find("eta"), std::string::npos) << text;
  EXPECT_NE(text.find("v4 (2 sources"), std::string::npos) << text;

  ViewSet lonely = views_;
  lonely[1].neighbors.clear();
  EXPECT_THROW(
      {
        try {
          inference.PredictRaw(lonely, {1}, [&](int v) { return images_[v]; }, [](int, RawViewDepth&&) {});
        } catch (const Error& e) {
          EXPECT_NE(std::string(e.what()).find("'v1' has no neighbours"), std::string::npos) << e.what();
          throw;
        }
      },
      Error);
  // An image that does not match its camera.
  EXPECT_THROW(inference.PredictRaw(views_, {0}, [&](int) { return RgbImage(10, 10); }, [](int, RawViewDepth&&) {}),
               Error);
  options.checkpoint_path = dir_ / "missing.ckpt";
  EXPECT_THROW(SceneInference bad(options), Error);
}

}  // namespace
}  // namespace network
}  // namespace mvs2
