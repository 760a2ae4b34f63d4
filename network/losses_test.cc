#include "network/losses.h"

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <functional>
#include <iostream>

#include <gtest/gtest.h>
#include <torch/torch.h>

#include "core/error.h"
#include "network/testing_scene.h"

namespace mvs2 {
namespace network {
namespace {

double Phi(double s) { return std::sqrt(s * s + 1e-6); }

double Scalar(const torch::Tensor& t) { return t.item<double>(); }

// A smooth random texture (B, C, H, W) in about [0.2, 0.8].
torch::Tensor Texture(int64_t B, int64_t C, int64_t H, int64_t W, int seed) {
  torch::manual_seed(seed);
  const torch::Tensor coarse = torch::rand({B, C, H / 2 + 1, W / 2 + 1});
  namespace F = torch::nn::functional;
  const torch::Tensor fine =
      F::interpolate(coarse, F::InterpolateFuncOptions().size(std::vector<int64_t>{H, W}).mode(torch::kBilinear)
                                 .align_corners(false));
  return 0.2 + 0.6 * fine;
}

struct SlantedScene {
  std::vector<test::SyntheticView> views;
  NetworkInput input;
  torch::Tensor depth;
  explicit SlantedScene(int num_views = 3, int width = 64, int height = 48) {
    const test::SyntheticScene scene = test::SlantedPlaneScene();
    const auto cameras = test::CameraRow(num_views, width, height, 1.0);
    for (int k = 0; k < num_views; ++k) {
      views.push_back(test::RenderView(scene, cameras[k].first, cameras[k].second, "v" + std::to_string(k), 3, 8));
    }
    input = test::MakeInput(views);
    depth = test::DepthTensor(views);
  }
};

NetworkOutput DepthOutput(const torch::Tensor& depth) {
  NetworkOutput output;
  output.depth = depth;
  return output;
}

TEST(LossOptionsTest, DefaultsAreThePapersAndTextRoundTrips) {
  LossOptions options;
  options.Check();
  EXPECT_EQ(options.unary_weight, 0.8);
  EXPECT_EQ(options.smoothness_weight, 0.1);
  EXPECT_EQ(options.l1_weight, 0.5);
  EXPECT_EQ(options.gradient_weight, 0.8);
  EXPECT_EQ(options.ssim_weight, 0.5);
  EXPECT_EQ(options.census_weight, 0.2);
  EXPECT_EQ(options.image_consistency_weight, 0.3);
  EXPECT_EQ(options.depth_consistency_weight, 0.3);
  options.use_brightness_consistency = false;
  options.occlusion_depth_tau = 0.0123456789;
  options.census_window = 5;
  EXPECT_EQ(LossOptions::FromText(options.ToText()), options);
  EXPECT_NE(LossOptions::FromText(options.ToText()), LossOptions());
}

TEST(LossOptionsTest, BadFieldsAndTextAreNamed) {
  auto message = [](const std::function<void()>& f) {
    try {
      f();
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  LossOptions bad;
  bad.census_weight = -1;
  EXPECT_NE(message([&] { bad.Check(); }).find("census_weight"), std::string::npos);
  LossOptions window;
  window.census_window = 4;
  EXPECT_NE(message([&] { window.Check(); }).find("census_window"), std::string::npos);
  std::string text = LossOptions().ToText();
  EXPECT_NE(message([&] { LossOptions::FromText(text + "bogus=1\n"); }).find("bogus"), std::string::npos);
  const std::string missing = text.substr(text.find('\n') + 1);
  EXPECT_NE(message([&] { LossOptions::FromText(missing); }).find("use_unary"), std::string::npos);
  EXPECT_NE(message([&] { LossOptions::Ablation("nope"); }).find("nope"), std::string::npos);
}

TEST(LossOptionsTest, AblationsMatchThePapersTables) {
  const LossOptions none = LossOptions::Ablation("no_consistency");
  EXPECT_TRUE(none.use_unary && none.use_smoothness);
  EXPECT_FALSE(none.use_image_consistency || none.use_depth_consistency || none.use_brightness_consistency);
  const LossOptions bc = LossOptions::Ablation("bc_only");
  EXPECT_TRUE(bc.use_brightness_consistency);
  EXPECT_FALSE(bc.use_image_consistency || bc.use_depth_consistency);
  const LossOptions cc = LossOptions::Ablation("cc_only");
  EXPECT_TRUE(cc.use_image_consistency && cc.use_depth_consistency);
  EXPECT_FALSE(cc.use_brightness_consistency);
  EXPECT_EQ(LossOptions::Ablation("full"), LossOptions());
}

TEST(LossTermsTest, RobustPenaltyAndL1AgainstHandValues) {
  EXPECT_NEAR(Scalar(RobustPenalty(torch::tensor(0.0))), 0.001, 1e-9);
  EXPECT_NEAR(Scalar(RobustPenalty(torch::tensor(-0.3))), Phi(0.3), 1e-7);
  const torch::Tensor x = torch::full({1, 3, 4, 5}, 0.5);
  torch::Tensor y = x.clone();
  y.select(1, 0).add_(0.2);  // only channel 0 differs
  const torch::Tensor map = RobustL1Map(x, y);
  ASSERT_EQ(map.sizes(), torch::IntArrayRef({1, 1, 4, 5}));
  EXPECT_NEAR(Scalar(map.mean()), (Phi(0.2) + 2 * Phi(0.0)) / 3, 1e-6);
}

TEST(LossTermsTest, GradientDistanceAgainstHandValues) {
  // x is a ramp of slope 0.1 per column, y constant: grad x - grad y = (0.1, 0) except on the last column.
  const torch::Tensor x = (0.1 * torch::arange(6, torch::kFloat)).view({1, 1, 1, 6}).expand({1, 2, 4, 6}).contiguous();
  const torch::Tensor y = torch::full({1, 2, 4, 6}, 0.3);
  const torch::Tensor map = GradientDistanceMap(x, y);
  EXPECT_NEAR(map[0][0][1][2].item<double>(), 0.5 * (Phi(0.1) + Phi(0.0)), 1e-6);
  EXPECT_NEAR(map[0][0][1][5].item<double>(), Phi(0.0), 1e-6);
  // A constant offset has no gradient: a perfect match everywhere.
  EXPECT_NEAR(Scalar(GradientDistanceMap(x, x + 0.2).max()), 0.001, 1e-6);
}

TEST(LossTermsTest, SsimAgainstHandValuesAndBrightnessOffset) {
  // Constant images a and b: no variance, SSIM = (2ab + C1) / (a^2 + b^2 + C1).
  const double a = 0.4, b = 0.6, C1 = 1e-4;
  const torch::Tensor map = SsimDissimilarityMap(torch::full({1, 3, 5, 5}, a), torch::full({1, 3, 5, 5}, b));
  const double ssim = (2 * a * b + C1) / (a * a + b * b + C1);
  EXPECT_NEAR(Scalar(map.mean()), (1 - ssim) / 2, 1e-4);  // float32 cancellation in E[x^2] - E[x]^2
  EXPECT_NEAR(Scalar(map.max() - map.min()), 0.0, 1e-6);
  // Identical images: SSIM 1.
  const torch::Tensor texture = Texture(2, 3, 16, 20, 1);
  EXPECT_NEAR(Scalar(SsimDissimilarityMap(texture, texture).abs().max()), 0.0, 1e-4);
  // A brightness offset changes only the luminance factor: the structure (variances, covariance) is untouched,
  // so the dissimilarity is that of the window means alone, far below what L1 sees.
  const double offset = 0.05;
  const torch::Tensor shifted = SsimDissimilarityMap(texture, texture + offset);
  namespace F = torch::nn::functional;
  const torch::Tensor mu = F::avg_pool2d(F::pad(texture, F::PadFuncOptions({1, 1, 1, 1}).mode(torch::kReflect)),
                                         F::AvgPool2dFuncOptions(3).stride(1));
  const torch::Tensor luminance = (2 * mu * (mu + offset) + C1) / (mu * mu + (mu + offset) * (mu + offset) + C1);
  const torch::Tensor expected = ((1 - luminance) / 2).mean(1, true);
  EXPECT_LT(Scalar((shifted - expected).abs().max()), 1e-4);
  EXPECT_LT(Scalar(shifted.mean()), 0.1 * offset);
}

TEST(LossTermsTest, CensusAgainstHandValuesAndBrightnessOffset) {
  // One bright pixel in the middle of a 5x5 black image, 3x3 windows.
  torch::Tensor x = torch::zeros({1, 1, 5, 5});
  x[0][0][2][2] = 0.1;
  const torch::Tensor census = SoftCensus(x, 3);
  ASSERT_EQ(census.sizes(), torch::IntArrayRef({1, 8, 5, 5}));
  const double d = 25.5, t = d / std::sqrt(0.81 + d * d);
  // At the bright pixel every neighbour is darker by d; at its right neighbour only the left neighbour differs.
  for (int k = 0; k < 8; ++k) EXPECT_NEAR(census[0][k][2][2].item<double>(), -t, 1e-5);
  EXPECT_NEAR(census[0][3][2][3].item<double>(), t, 1e-5);  // neighbour k = 3 is (dy, dx) = (0, -1)
  EXPECT_NEAR(Scalar(census.select(1, 3).sum()), t - t, 1e-5);  // +t at (2, 3), -t at (2, 2)
  const torch::Tensor distance = CensusDistanceMap(x, torch::zeros_like(x), 3);
  EXPECT_NEAR(distance[0][0][2][2].item<double>(), Phi(t), 1e-5);
  EXPECT_NEAR(distance[0][0][2][3].item<double>(), (Phi(t) + 7 * Phi(0)) / 8, 1e-5);
  EXPECT_NEAR(distance[0][0][0][0].item<double>(), Phi(0), 1e-6);
  // Exactly invariant to a brightness offset (also at the replicated borders), not to a different texture.
  const torch::Tensor texture = Texture(2, 3, 16, 20, 2);
  EXPECT_NEAR(Scalar(CensusDistanceMap(texture, texture + 0.1, 7).max()), 0.001, 1e-5);
  EXPECT_GT(Scalar(CensusDistanceMap(texture, Texture(2, 3, 16, 20, 3), 7).mean()), 0.05);
}

TEST(LossTermsTest, UnaryTermCombinesTheFourTermsOverTheMask) {
  // Constant images 0.4 and 0.5: L1 phi(0.1), no gradient, SSIM of the means, census all zero.
  const torch::Tensor target = torch::full({2, 3, 8, 8}, 0.4), synthesized = torch::full({2, 3, 8, 8}, 0.5);
  torch::Tensor mask = torch::zeros({2, 1, 8, 8});
  mask.slice(3, 0, 4).fill_(1.0);
  const LossOptions options;
  const torch::Tensor unary = UnaryTerm(target, synthesized, mask, options);
  ASSERT_EQ(unary.sizes(), torch::IntArrayRef({2}));
  const double ssim = (2 * 0.4 * 0.5 + 1e-4) / (0.16 + 0.25 + 1e-4);
  // Inside the mask, away from its edge, every window sees 0.5; at the edge (column 3) the filled target
  // shows up in the windows, so compare a mask whose edge is the image border instead.
  mask.fill_(1.0);
  const double expected = 0.5 * Phi(0.1) + 0.8 * Phi(0) + 0.5 * (1 - ssim) / 2 + 0.2 * Phi(0);
  EXPECT_NEAR(Scalar(UnaryTerm(target, synthesized, mask, options)[0]), expected, 1e-5);
  // Where the mask is 0 the synthesis does not count at all.
  torch::Tensor garbage = synthesized.clone();
  garbage.slice(3, 4).fill_(7.0);
  torch::Tensor half = torch::zeros({2, 1, 8, 8});
  half.slice(3, 0, 4).fill_(1.0);
  EXPECT_NEAR(Scalar(UnaryTerm(target, garbage, half, options)[1]), Scalar(unary[1]), 1e-6);
  // Identical images: the phi floor of the three robust terms only.
  const torch::Tensor texture = Texture(1, 3, 12, 12, 4);
  EXPECT_NEAR(Scalar(UnaryTerm(texture, texture, torch::ones({1, 1, 12, 12}), options)[0]), 1.5 * 0.001, 1e-5);
  // An empty mask gives 0; switched-off sub-terms are not counted.
  EXPECT_EQ(Scalar(UnaryTerm(target, synthesized, torch::zeros({2, 1, 8, 8}), options)[0]), 0.0);
  LossOptions l1_only;
  l1_only.gradient_weight = l1_only.ssim_weight = l1_only.census_weight = 0.0;
  EXPECT_NEAR(Scalar(UnaryTerm(target, synthesized, mask, l1_only)[0]), 0.5 * Phi(0.1), 1e-6);
}

TEST(LossTermsTest, SmoothnessAgainstHandValues) {
  const LossOptions options;
  // Depth 1 + 0.1 x (x = column) on a constant image: normalised by its mean m, |grad D| = 0.1 / m on the
  // W - 1 horizontal differences, everything else 0.
  const int64_t H = 4, W = 6;
  const torch::Tensor depth = (1.0 + 0.1 * torch::arange(W, torch::kFloat)).view({1, 1, 1, W}).expand({1, 1, H, W});
  const double m = 1.0 + 0.1 * (W - 1) / 2.0;
  const torch::Tensor flat = torch::full({1, 3, H, W}, 0.5);
  EXPECT_NEAR(Scalar(SmoothnessTerm(depth, flat, options)[0]), 0.1 / m, 1e-6);
  // Scale-free.
  EXPECT_NEAR(Scalar(SmoothnessTerm(10.0 * depth, flat, options)[0]), 0.1 / m, 1e-6);
  // An image ramp of slope s along x weighs the first-order term by exp(-0.5 s); its second difference is 0.
  const double s = 0.4;
  const torch::Tensor ramp = (s * torch::arange(W, torch::kFloat)).view({1, 1, 1, W}).expand({1, 3, H, W});
  EXPECT_NEAR(Scalar(SmoothnessTerm(depth, ramp, options)[0]), std::exp(-0.5 * s) * 0.1 / m, 1e-6);
  // Second order: D = 1 + 0.1 x^2 has |grad^2 D| = 0.2 / m' in x.
  const torch::Tensor x = torch::arange(W, torch::kFloat);
  const torch::Tensor quadratic = (1.0 + 0.1 * x * x).view({1, 1, 1, W}).expand({1, 1, H, W});
  const double mq = Scalar((1.0 + 0.1 * x * x).mean());
  const double first = Scalar((0.1 * (2 * x.slice(0, 0, -1) + 1)).mean()) / mq;
  EXPECT_NEAR(Scalar(SmoothnessTerm(quadratic, flat, options)[0]), first + 0.2 / mq, 1e-5);
  // A constant depth costs nothing.
  EXPECT_NEAR(Scalar(SmoothnessTerm(torch::full({2, 1, H, W}, 3.0), flat.expand({2, 3, H, W}), options).max()), 0.0,
              1e-7);
}

TEST(LossTermsTest, DepthConsistencyAgainstHandValues) {
  const torch::Tensor depth = torch::full({2, 1, 3, 4}, 2.0);
  torch::Tensor reprojected = torch::full({2, 1, 3, 4}, 2.2);
  torch::Tensor mask = torch::ones({2, 1, 3, 4});
  reprojected[1].fill_(2.0);
  const torch::Tensor term = DepthConsistencyTerm(depth, reprojected, mask);
  EXPECT_NEAR(term[0].item<double>(), Phi(0.1), 1e-6);  // 0.2 relative to the mean depth 2
  EXPECT_NEAR(term[1].item<double>(), 0.001, 1e-7);
  // Masked pixels do not count.
  reprojected[0][0][0][0] = 100.0;
  mask[0][0][0][0] = 0.0;
  EXPECT_NEAR(DepthConsistencyTerm(depth, reprojected, mask)[0].item<double>(), Phi(0.1), 1e-6);
}

TEST(LossSynthesisTest, ExactDepthsSynthesiseEveryViewAndReturnIt) {
  const SlantedScene scene;
  const LossOptions options;
  const PairSyntheses s = SynthesizePairs(scene.input.images, scene.depth, scene.input.K, scene.input.world_to_cam,
                                          options, true, true);
  ASSERT_EQ(s.pairs.size(), 6u);
  ASSERT_EQ(s.first.sizes(), torch::IntArrayRef({6, 3, 48, 64}));
  for (size_t p = 0; p < s.pairs.size(); ++p) {
    const int64_t i = s.pairs[p].first;
    const torch::Tensor I_i = scene.input.images[i];
    const double first_coverage = Scalar(s.first_mask[p].mean());
    const double second_coverage = Scalar(s.second_mask[p].mean());
    EXPECT_GT(first_coverage, 0.6) << "pair " << p;
    EXPECT_GT(second_coverage, 0.5) << "pair " << p;
    // Bilinear resampling of a smooth texture: small errors, not exact.
    const double first_error = Scalar(((s.first[p] - I_i).abs() * s.first_mask[p]).sum() / s.first_mask[p].sum() / 3);
    const double second_error =
        Scalar(((s.second[p] - I_i).abs() * s.second_mask[p]).sum() / s.second_mask[p].sum() / 3);
    EXPECT_LT(first_error, 0.01) << "pair " << p;
    EXPECT_LT(second_error, 0.015) << "pair " << p;
    const double depth_error = Scalar(((s.reprojected_depth[p] - scene.depth[i]).abs() * s.depth_mask[p]).sum() /
                                      s.depth_mask[p].sum());
    EXPECT_LT(depth_error, 1e-3) << "pair " << p;
  }
  // The terms at the exact depth sit near their phi floors.
  EXPECT_LT(Scalar(ImageConsistencyTerm(scene.input.images, s, options).max()), 0.8 * 0.03);
  EXPECT_LT(Scalar(DepthConsistencyTerm(scene.depth.index_select(0, torch::tensor({0, 0, 1, 1, 2, 2}, torch::kLong)),
                                        s.reprojected_depth, s.depth_mask)
                       .max()),
            0.0015);
  const torch::Tensor brightness = BrightnessConsistencyTerm(scene.input.images, s, options);
  ASSERT_EQ(brightness.sizes(), torch::IntArrayRef({3}));
  EXPECT_LT(Scalar(brightness.max()), 0.8 * 0.03);
}

TEST(LossSynthesisTest, WrongDepthsRaiseEveryPairTerm) {
  const SlantedScene scene;
  const LossOptions options;
  auto terms = [&](const torch::Tensor& depth) {
    const PairSyntheses s =
        SynthesizePairs(scene.input.images, depth, scene.input.K, scene.input.world_to_cam, options, true, true);
    std::vector<int64_t> is;
    for (const auto& pair : s.pairs) is.push_back(pair.first);
    const torch::Tensor targets = scene.input.images.index_select(0, torch::tensor(is));
    return std::vector<double>{Scalar(UnaryTerm(targets, s.first, s.first_mask, options).mean()),
                               Scalar(ImageConsistencyTerm(scene.input.images, s, options).mean()),
                               Scalar(DepthConsistencyTerm(depth.index_select(0, torch::tensor(is)),
                                                           s.reprojected_depth, s.depth_mask)
                                          .mean()),
                               Scalar(BrightnessConsistencyTerm(scene.input.images, s, options).mean())};
  };
  const std::vector<double> exact = terms(scene.depth);
  // One view's depth wrong: its pairs disagree in image and in depth.
  torch::Tensor wrong = scene.depth.clone();
  wrong[1].mul_(1.15);
  LossOptions unmasked = options;
  unmasked.use_occlusion_mask = false;  // the check would (rightly) mask most of a wrong view out
  const PairSyntheses s = SynthesizePairs(scene.input.images, wrong, scene.input.K, scene.input.world_to_cam,
                                          unmasked, true, true);
  std::vector<int64_t> is;
  for (const auto& pair : s.pairs) is.push_back(pair.first);
  const torch::Tensor targets = scene.input.images.index_select(0, torch::tensor(is));
  EXPECT_GT(Scalar(UnaryTerm(targets, s.first, s.first_mask, unmasked).mean()), 2 * exact[0]);
  EXPECT_GT(Scalar(ImageConsistencyTerm(scene.input.images, s, unmasked).mean()), 2 * exact[1]);
  EXPECT_GT(Scalar(DepthConsistencyTerm(wrong.index_select(0, torch::tensor(is)), s.reprojected_depth, s.depth_mask)
                       .mean()),
            10 * exact[2]);
  EXPECT_GT(Scalar(BrightnessConsistencyTerm(scene.input.images, s, unmasked).mean()), 2 * exact[3]);
}

TEST(LossTest, TotalIsTheSumOfTheListedTermsAndSwitchesRemoveThem) {
  const SlantedScene scene;
  const LossTerms full = ComputeUnsupervisedLoss(scene.input, DepthOutput(scene.depth * 1.05), LossOptions());
  std::vector<std::string> names;
  double sum = 0.0;
  for (const auto& term : full.terms) {
    names.push_back(term.first);
    sum += Scalar(term.second);
    EXPECT_GT(Scalar(term.second), 0.0) << term.first;
  }
  EXPECT_EQ(names, (std::vector<std::string>{"unary", "smoothness", "image_consistency", "depth_consistency",
                                             "brightness_consistency"}));
  EXPECT_NEAR(Scalar(full.total), sum, 1e-5);
  const LossTerms none = ComputeUnsupervisedLoss(scene.input, DepthOutput(scene.depth * 1.05),
                                                 LossOptions::Ablation("no_consistency"));
  ASSERT_EQ(none.terms.size(), 2u);
  EXPECT_EQ(none.terms[0].first, "unary");
  EXPECT_EQ(none.terms[1].first, "smoothness");
  EXPECT_NEAR(Scalar(none.terms[0].second), Scalar(full.terms[0].second), 1e-6);
  EXPECT_LT(Scalar(none.total), Scalar(full.total));
  const LossTerms bc =
      ComputeUnsupervisedLoss(scene.input, DepthOutput(scene.depth * 1.05), LossOptions::Ablation("bc_only"));
  ASSERT_EQ(bc.terms.size(), 3u);
  EXPECT_EQ(bc.terms[2].first, "brightness_consistency");
  const LossTerms cc =
      ComputeUnsupervisedLoss(scene.input, DepthOutput(scene.depth * 1.05), LossOptions::Ablation("cc_only"));
  ASSERT_EQ(cc.terms.size(), 4u);
  EXPECT_EQ(cc.terms[3].first, "depth_consistency");
  LossOptions nothing;
  nothing.use_unary = nothing.use_smoothness = false;
  nothing.use_image_consistency = nothing.use_depth_consistency = nothing.use_brightness_consistency = false;
  const LossTerms empty = ComputeUnsupervisedLoss(scene.input, DepthOutput(scene.depth), nothing);
  EXPECT_TRUE(empty.terms.empty());
  EXPECT_EQ(Scalar(empty.total), 0.0);
}

TEST(LossTest, FullLossIsLowestAtTheTrueDepth) {
  const SlantedScene scene;
  const LossOptions options;
  const double exact = Scalar(ComputeUnsupervisedLoss(scene.input, DepthOutput(scene.depth), options).total);
  for (const double scale : {0.9, 0.95, 1.05, 1.1}) {
    const double scaled =
        Scalar(ComputeUnsupervisedLoss(scene.input, DepthOutput(scene.depth * scale), options).total);
    EXPECT_GT(scaled, 1.5 * exact) << "scale " << scale;
  }
  // Also with noise, which the smoothness and the consistency terms see.
  torch::manual_seed(5);
  const torch::Tensor noisy = scene.depth * (1.0 + 0.03 * torch::randn_like(scene.depth));
  EXPECT_GT(Scalar(ComputeUnsupervisedLoss(scene.input, DepthOutput(noisy), options).total), 1.5 * exact);
}

TEST(LossTest, GradientFlowsToEveryViewsDepth) {
  const SlantedScene scene;
  const torch::Tensor depth = (scene.depth * 1.05).requires_grad_(true);
  const LossTerms loss = ComputeUnsupervisedLoss(scene.input, DepthOutput(depth), LossOptions());
  loss.total.backward();
  ASSERT_TRUE(depth.grad().defined());
  EXPECT_TRUE(torch::isfinite(depth.grad()).all().item<bool>());
  for (int i = 0; i < 3; ++i) EXPECT_GT(Scalar(depth.grad()[i].abs().sum()), 0.0) << "view " << i;
  // Each consistency term alone reaches the depth too.
  for (const char* name : {"image_consistency", "depth_consistency", "brightness_consistency"}) {
    const torch::Tensor d = (scene.depth * 1.05).requires_grad_(true);
    for (const auto& term : ComputeUnsupervisedLoss(scene.input, DepthOutput(d), LossOptions()).terms) {
      if (term.first == name) term.second.backward();
    }
    ASSERT_TRUE(d.grad().defined()) << name;
    EXPECT_GT(Scalar(d.grad().abs().sum()), 0.0) << name;
  }
}

TEST(LossTest, BadInputIsNamed) {
  const SlantedScene scene;
  try {
    ComputeUnsupervisedLoss(scene.input, DepthOutput(scene.depth.slice(3, 0, 10)), LossOptions());
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("output.depth"), std::string::npos) << e.what();
  }
}

// Loss forward + backward at the training size (N = 3, 256 x 192); MVS2_LOSS_BENCH=1 runs it.
TEST(LossTest, TrainingSizeTiming) {
  if (!std::getenv("MVS2_LOSS_BENCH")) GTEST_SKIP() << "set MVS2_LOSS_BENCH=1 to time the loss at 256x192, N=3";
  const SlantedScene scene(3, 256, 192);
  const LossOptions options;
  for (int run = 0; run < 4; ++run) {
    const torch::Tensor depth = (scene.depth * 1.03).requires_grad_(true);
    const auto start = std::chrono::steady_clock::now();
    const LossTerms loss = ComputeUnsupervisedLoss(scene.input, DepthOutput(depth), options);
    const auto mid = std::chrono::steady_clock::now();
    loss.total.backward();
    const auto end = std::chrono::steady_clock::now();
    std::cout << "loss forward " << std::chrono::duration<double>(mid - start).count() << " s, backward "
              << std::chrono::duration<double>(end - mid).count() << " s (threads "
              << torch::get_num_threads() << ")" << std::endl;
  }
  for (const char* name : {"no_consistency", "cc_only", "bc_only"}) {
    const torch::Tensor depth = (scene.depth * 1.03).requires_grad_(true);
    const auto start = std::chrono::steady_clock::now();
    ComputeUnsupervisedLoss(scene.input, DepthOutput(depth), LossOptions::Ablation(name)).total.backward();
    std::cout << name << ": forward + backward "
              << std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count() << " s" << std::endl;
  }
}

}  // namespace
}  // namespace network
}  // namespace mvs2
