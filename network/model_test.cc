#include "network/model.h"

#include <array>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <torch/torch.h>

#include "core/error.h"
#include "network/regression.h"
#include "network/testing_scene.h"

namespace mvs2 {
namespace network {
namespace {

NetworkOptions TinyOptions() {
  NetworkOptions options;
  options.num_depths = 12;
  options.base_channels = 4;
  options.feature_channels = 4;
  options.guidance_channels = 4;
  options.regularizer_channels = 4;
  options.spn_iterations = 3;
  return options;
}

std::vector<test::SyntheticView> BoxViews(int num_views, int width, int height) {
  const test::SyntheticScene scene = test::BoxScene();
  std::vector<test::SyntheticView> views;
  const auto cameras = test::CameraRow(num_views, width, height, 0.8);
  for (int k = 0; k < num_views; ++k) {
    views.push_back(test::RenderView(scene, cameras[k].first, cameras[k].second, "v" + std::to_string(k), 3.0, 7.0));
  }
  return views;
}

TEST(RegressionTest, SoftArgminOfAOneHotVolumeIsThatPlanesDepth) {
  for (const bool inverse : {false, true}) {
    const int64_t D = 8;
    const torch::Tensor lo = torch::tensor({2.0f}), hi = torch::tensor({6.0f});
    const torch::Tensor planes = PlaneDepths(lo, hi, D, inverse);  // (1, D)
    // Pixel (r, c) puts all its mass on plane (r * 3 + c) % D.
    const torch::Tensor index = (torch::arange(4).view({4, 1}) * 3 + torch::arange(3).view({1, 3})) % D;
    const torch::Tensor prob = torch::one_hot(index, D).permute({2, 0, 1}).unsqueeze(0).to(torch::kFloat);
    const torch::Tensor s = SoftArgmin(prob);
    const torch::Tensor depth = ToDepth(s, lo, hi, inverse);
    for (int64_t r = 0; r < 4; ++r)
      for (int64_t c = 0; c < 3; ++c) {
        const int64_t k = index[r][c].item<int64_t>();
        EXPECT_NEAR(depth[0][0][r][c].item<float>(), planes[0][k].item<float>(), 1e-4) << "inverse " << inverse;
      }
    EXPECT_NEAR(ProbabilityMassAround(prob, s).min().item<float>(), 1.0f, 1e-6);
    EXPECT_TRUE(torch::allclose(FromDepth(depth, lo, hi, inverse), s, 1e-5, 1e-5));
  }
  // A softmax with a dominant logit is close to one-hot.
  const torch::Tensor logits = torch::zeros({1, 16, 1, 1}).index_put_({0, 5}, 30.0f);
  EXPECT_NEAR(SoftArgmin(torch::softmax(logits, 1)).item<float>(), 5.0f / 15.0f, 1e-5);
}

TEST(RegressionTest, ConfidenceIsTheMassAroundTheEstimate) {
  const torch::Tensor uniform = torch::full({1, 16, 2, 2}, 1.0f / 16.0f);
  EXPECT_NEAR(ProbabilityMassAround(uniform, SoftArgmin(uniform)).max().item<float>(), 0.25f, 1e-6);
  torch::Tensor split = torch::zeros({1, 16, 1, 1});
  split[0][3] = 0.5f;
  split[0][12] = 0.5f;  // bimodal: the estimate falls between the modes, far from both
  EXPECT_LT(ProbabilityMassAround(split, SoftArgmin(split)).item<float>(), 0.01f);
}

TEST(CostVolumeTest, VarianceCountsOnlyTheViewsThatSeeAVoxel) {
  torch::manual_seed(3);
  const torch::Tensor ref = torch::randn({3, 4, 5});
  // Source 0 agrees with the reference everywhere; source 1 sees nothing (zero, invalid).
  const torch::Tensor warped =
      torch::stack({ref.unsqueeze(1).expand({3, 2, 4, 5}), torch::zeros({3, 2, 4, 5})});
  const torch::Tensor valid = torch::stack({torch::ones({2, 4, 5}), torch::zeros({2, 4, 5})});
  const torch::Tensor cost = BuildCostVolume(ref, warped, valid);
  ASSERT_EQ(cost.sizes(), torch::IntArrayRef({1, 4, 2, 4, 5}));
  EXPECT_LT(cost.slice(1, 0, 3).abs().max().item<float>(), 1e-5);  // variance
  EXPECT_NEAR(cost[0][3].min().item<float>(), 0.5f, 1e-6);         // half the sources see it
  // With source 1 valid, its zeros disagree with the reference: the variance becomes ref^2 * 2 / 9.
  const torch::Tensor all_valid = torch::ones({2, 2, 4, 5});
  const torch::Tensor biased = BuildCostVolume(ref, warped, all_valid);
  EXPECT_TRUE(torch::allclose(biased[0].slice(0, 0, 3).select(1, 0), ref * ref * 2.0 / 9.0, 1e-4, 1e-5));
}

TEST(CostVolumeTest, ReferenceFeaturesEnterAsIfRepeatedOverTheDepthPlanes) {
  // The 2D shortcut for the reference's share equals one 3D conv over the explicit concatenation.
  torch::manual_seed(12);
  for (const int64_t D : {2, 3, 7}) {
    CostInputConv conv(4, 6);
    conv->eval();
    const torch::Tensor volume = torch::randn({1, 5, D, 6, 9});
    const torch::Tensor ref = torch::randn({1, 4, 6, 9});
    const torch::Tensor explicit_volume =
        torch::cat({volume.slice(1, 0, 4), ref.unsqueeze(2).expand({1, 4, D, 6, 9}), volume.slice(1, 4, 5)}, 1);
    EXPECT_TRUE(torch::allclose(conv->forward(volume, ref), conv->ForwardConcatenated(explicit_volume), 1e-4, 1e-5))
        << "D = " << D;
  }
}

TEST(CostVolumeTest, VarianceOnlyIgnoresTheReferenceFeatures) {
  // The MVSNet-style ablation (Table 2 (b)): no weights for the reference channels, and their values do not
  // change the output; it still equals a conv over the [variance, seen] channels of the concatenation.
  torch::manual_seed(13);
  CostInputConv conv(4, 6, /*reference_features=*/false);
  conv->eval();
  for (const auto& p : conv->named_parameters()) EXPECT_EQ(p.key().find("ref_weight"), std::string::npos);
  const torch::Tensor volume = torch::randn({1, 5, 3, 6, 9});
  const torch::Tensor out = conv->forward(volume, torch::randn({1, 4, 6, 9}));
  EXPECT_TRUE(torch::allclose(out, conv->forward(volume, torch::randn({1, 4, 6, 9}))));
  const torch::Tensor explicit_volume =
      torch::cat({volume.slice(1, 0, 4), torch::randn({1, 4, 3, 6, 9}), volume.slice(1, 4, 5)}, 1);
  EXPECT_TRUE(torch::allclose(out, conv->ForwardConcatenated(explicit_volume), 1e-4, 1e-5));
  // With the reference features, the same volume gives another output when the reference changes.
  CostInputConv with_ref(4, 6);
  with_ref->eval();
  EXPECT_FALSE(torch::allclose(with_ref->forward(volume, torch::randn({1, 4, 6, 9})),
                               with_ref->forward(volume, torch::randn({1, 4, 6, 9}))));
}

TEST(ModelTest, RegulariserAcceptsAnySize) {
  CostRegularizer net(2, 2);
  const torch::Tensor logits = net->forward(torch::randn({1, 3, 7, 5, 9}), torch::randn({1, 2, 5, 9}));
  EXPECT_EQ(logits.sizes(), torch::IntArrayRef({1, 7, 5, 9}));
}

TEST(ModelTest, LeanInferenceEqualsTheRegularisersForward) {
  // ForwardInference folds BatchNorm into the convs and works in place: the same logits to rounding, for
  // trained-looking BN statistics (not the identity of a fresh module), odd sizes (cropped skips) and both
  // input layers; it refuses to run where autograd or training mode would need forward()'s graph.
  torch::manual_seed(21);
  for (const bool reference_features : {true, false}) {
    CostRegularizer net(3, 4, reference_features);
    {
      torch::NoGradGuard no_grad;
      for (auto& buffer : net->named_buffers()) {
        if (buffer.key().find("running_mean") != std::string::npos) buffer.value().normal_(0.0, 0.5);
        if (buffer.key().find("running_var") != std::string::npos) buffer.value().uniform_(0.3, 2.0);
      }
      for (auto& parameter : net->named_parameters()) {
        if (parameter.key().find("bn.weight") != std::string::npos) parameter.value().uniform_(0.5, 1.5);
        if (parameter.key().find("bn.bias") != std::string::npos) parameter.value().normal_(0.0, 0.3);
      }
    }
    net->eval();
    torch::NoGradGuard no_grad;
    for (const auto& size : std::vector<std::array<int64_t, 3>>{{7, 5, 9}, {8, 8, 8}, {13, 6, 11}}) {
      const torch::Tensor volume = torch::randn({1, 4, size[0], size[1], size[2]});
      const torch::Tensor ref = torch::randn({1, 3, size[1], size[2]});
      const torch::Tensor expected = net->forward(volume, ref);
      const torch::Tensor lean = net->ForwardInference(volume.clone(), ref);
      ASSERT_EQ(lean.sizes(), expected.sizes());
      EXPECT_TRUE(torch::allclose(lean, expected, 1e-4, 1e-4))
          << "reference features " << reference_features << ", D x h x w = " << size[0] << "x" << size[1] << "x"
          << size[2] << ": max difference " << (lean - expected).abs().max().item<float>();
    }
  }
  CostRegularizer net(2, 2);
  net->eval();
  EXPECT_THROW(net->ForwardInference(torch::randn({1, 3, 4, 4, 4}), torch::randn({1, 2, 4, 4})), Error);
  torch::NoGradGuard no_grad;
  net->train();
  EXPECT_THROW(net->ForwardInference(torch::randn({1, 3, 4, 4, 4}), torch::randn({1, 2, 4, 4})), Error);
}

TEST(ModelTest, OddSizesArePaddedAndOutputsHaveTheInputResolution) {
  torch::manual_seed(4);
  MVS2Net net(TinyOptions());
  net->eval();
  const auto views = BoxViews(3, 50, 38);  // neither a multiple of 4
  const NetworkInput input = test::MakeInput(views);
  torch::NoGradGuard no_grad;
  const NetworkOutput out = net->forward(input);
  EXPECT_EQ(out.depth.sizes(), torch::IntArrayRef({3, 1, 38, 50}));
  EXPECT_EQ(out.confidence.sizes(), torch::IntArrayRef({3, 1, 38, 50}));
  EXPECT_EQ(out.coarse_depth.sizes(), torch::IntArrayRef({3, 1, 10, 13}));
  EXPECT_GE(out.depth.min().item<float>(), 3.0f - 1e-4f);
  EXPECT_LE(out.depth.max().item<float>(), 7.0f + 1e-4f);
  EXPECT_GE(out.confidence.min().item<float>(), 0.0f);
  EXPECT_LE(out.confidence.max().item<float>(), 1.0f);
  // Two views are a group too.
  NetworkInput pair = input;
  pair.images = input.images.slice(0, 0, 2);
  pair.K = input.K.slice(0, 0, 2);
  pair.world_to_cam = input.world_to_cam.slice(0, 0, 2);
  pair.depth_min = input.depth_min.slice(0, 0, 2);
  pair.depth_max = input.depth_max.slice(0, 0, 2);
  EXPECT_EQ(net->forward(pair).depth.size(0), 2);
}

TEST(ModelTest, EveryViewIsTheReferenceWithTheSameWeights) {
  // Reordering the group reorders the outputs: no view is special.
  torch::manual_seed(5);
  MVS2Net net(TinyOptions());
  net->eval();
  const auto views = BoxViews(3, 32, 24);
  const NetworkInput input = test::MakeInput(views);
  const torch::Tensor order = torch::tensor({2, 0, 1}, torch::kLong);
  NetworkInput permuted;
  permuted.images = input.images.index_select(0, order);
  permuted.K = input.K.index_select(0, order);
  permuted.world_to_cam = input.world_to_cam.index_select(0, order);
  permuted.depth_min = input.depth_min.index_select(0, order);
  permuted.depth_max = input.depth_max.index_select(0, order);
  torch::NoGradGuard no_grad;
  const torch::Tensor a = net->forward(input).depth.index_select(0, order);
  const torch::Tensor b = net->forward(permuted).depth;
  EXPECT_TRUE(torch::allclose(a, b, 1e-4, 1e-5)) << (a - b).abs().max().item<float>();
}

TEST(ModelTest, GradientReachesEveryParameter) {
  torch::manual_seed(6);
  for (const bool inverse : {false, true}) {
    NetworkOptions options = TinyOptions();
    options.inverse_depth = inverse;
    MVS2Net net(options);
    net->train();
    const NetworkInput input = test::MakeInput(BoxViews(3, 32, 24));
    const NetworkOutput out = net->forward(input);
    const torch::Tensor loss = (out.depth * torch::randn_like(out.depth)).sum();
    loss.backward();
    int64_t count = 0;
    for (const auto& p : net->named_parameters()) {
      ASSERT_TRUE(p.value().grad().defined()) << p.key();
      EXPECT_GT(p.value().grad().abs().sum().item<double>(), 0.0) << p.key();
      EXPECT_TRUE(torch::isfinite(p.value().grad()).all().item<bool>()) << p.key();
      ++count;
    }
    EXPECT_GT(count, 50);
  }
}

TEST(ModelTest, StagesCanBeSwitchedOff) {
  NetworkOptions options = TinyOptions();
  options.spn_iterations = 0;
  options.guided_upsampling = false;
  options.reference_features = false;
  MVS2Net net(options);
  for (const auto& p : net->named_parameters()) {
    EXPECT_EQ(p.key().find("spn"), std::string::npos) << p.key();
    EXPECT_EQ(p.key().find("upsampler"), std::string::npos) << p.key();
    EXPECT_EQ(p.key().find("ref_weight"), std::string::npos) << p.key();
  }
  net->eval();
  torch::NoGradGuard no_grad;
  const NetworkOutput out = net->forward(test::MakeInput(BoxViews(2, 32, 24)));
  EXPECT_TRUE(torch::equal(out.coarse_depth, out.refined_depth));
  EXPECT_EQ(out.depth.sizes(), torch::IntArrayRef({2, 1, 24, 32}));
}

TEST(ModelTest, BadInputIsRejected) {
  MVS2Net net(TinyOptions());
  NetworkInput input = test::MakeInput(BoxViews(2, 32, 24));
  input.depth_max = torch::tensor({7.0f, 2.0f});  // below depth_min of view 1
  try {
    net->forward(input);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("view 1"), std::string::npos) << e.what();
  }
  NetworkInput single = test::MakeInput(BoxViews(2, 32, 24));
  single.images = single.images.slice(0, 0, 1);
  EXPECT_THROW(net->forward(single), Error);
  NetworkOptions bad = TinyOptions();
  bad.num_depths = 0;
  EXPECT_THROW(MVS2Net{bad}, Error);
}

}  // namespace
}  // namespace network
}  // namespace mvs2
