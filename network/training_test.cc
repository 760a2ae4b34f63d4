// End-to-end check that warping, cost volume, regularisation and regression fit together: a few hundred steps
// of an unsupervised photometric loss on one small synthetic scene must lower the depth error clearly.
#include <cstdlib>
#include <iostream>

#include <gtest/gtest.h>
#include <torch/torch.h>

#include "network/model.h"
#include "network/photometric.h"
#include "network/testing_scene.h"

namespace mvs2 {
namespace network {
namespace {

TEST(PhotometricTest, LossIsSmallestAtTheTrueDepth) {
  const test::SyntheticScene scene = test::SlantedPlaneScene();
  const auto cameras = test::CameraRow(3, 64, 48, 1.2);
  std::vector<test::SyntheticView> views;
  for (int k = 0; k < 3; ++k) views.push_back(test::RenderView(scene, cameras[k].first, cameras[k].second, "v", 3, 8));
  const NetworkInput input = test::MakeInput(views);
  const torch::Tensor depth = test::DepthTensor(views);
  const double exact = ViewSynthesisL1(input.images, depth, input.K, input.world_to_cam).item<double>();
  for (const double scale : {0.9, 0.95, 1.05, 1.1}) {
    EXPECT_GT(ViewSynthesisL1(input.images, depth * scale, input.K, input.world_to_cam).item<double>(), 2.0 * exact)
        << "scale " << scale;
  }
  // A plane's depth is smooth, so the edge-aware term is small, and larger for a noisy depth.
  const double smooth = EdgeAwareSmoothness(depth, input.images, 10.0).item<double>();
  const double noisy =
      EdgeAwareSmoothness(depth * (1.0 + 0.05 * torch::rand_like(depth)), input.images, 10.0).item<double>();
  EXPECT_GT(noisy, 2.0 * smooth);
}

TEST(TrainingTest, PhotometricTrainingLowersTheDepthError) {
  torch::manual_seed(11);
  const test::SyntheticScene scene = test::SlantedPlaneScene();
  const auto cameras = test::CameraRow(3, 64, 48, 1.2);
  std::vector<test::SyntheticView> views;
  for (int k = 0; k < 3; ++k) views.push_back(test::RenderView(scene, cameras[k].first, cameras[k].second, "v", 3, 8));
  const NetworkInput input = test::MakeInput(views);
  const torch::Tensor truth = test::DepthTensor(views);

  NetworkOptions options;
  options.num_depths = 24;
  options.base_channels = 4;
  options.feature_channels = 8;
  options.guidance_channels = 8;
  options.regularizer_channels = 4;
  options.spn_iterations = 4;
  MVS2Net net(options);
  auto depth_error = [&] {
    net->eval();
    torch::NoGradGuard no_grad;
    const torch::Tensor depth = net->forward(input).depth;
    return ((depth - truth).abs().mean() / 5.0).item<double>();  // relative to the depth range [3, 8]
  };
  const double before = depth_error();
  torch::optim::Adam optimizer(net->parameters(), torch::optim::AdamOptions(2e-3));
  int steps = 250;
  if (const char* env = std::getenv("MVS2_TRAINING_TEST_STEPS")) steps = std::atoi(env);
  for (int step = 0; step < steps; ++step) {
    net->train();
    optimizer.zero_grad();
    const NetworkOutput out = net->forward(input);
    const torch::Tensor loss = ViewSynthesisL1(input.images, out.depth, input.K, input.world_to_cam) +
                               0.05 * EdgeAwareSmoothness(out.depth, input.images, 10.0);
    loss.backward();
    optimizer.step();
    if (step % 50 == 0) std::cout << "step " << step << " loss " << loss.item<double>() << std::endl;
  }
  const double after = depth_error();
  std::cout << "mean depth error / range: before " << before << ", after " << after << std::endl;
  EXPECT_LT(after, 0.5 * before);
  EXPECT_LT(after, 0.05);
}

}  // namespace
}  // namespace network
}  // namespace mvs2
