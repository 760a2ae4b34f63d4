#include "network/consistency.h"

#include <iostream>

#include <gtest/gtest.h>
#include <torch/torch.h>

#include "network/tensor_convert.h"
#include "network/testing_scene.h"

namespace mvs2 {
namespace network {
namespace {

struct BoxPair {
  test::SyntheticScene scene = test::BoxScene();
  std::vector<test::SyntheticView> views;
  torch::Tensor depth, K, T;
  BoxPair() {
    const auto cameras = test::CameraRow(2, 64, 48, 1.4);
    for (int k = 0; k < 2; ++k) {
      views.push_back(test::RenderView(scene, cameras[k].first, cameras[k].second, "v" + std::to_string(k), 3, 7));
    }
    depth = test::DepthTensor(views);
    const NetworkInput input = test::MakeInput(views);
    K = input.K;
    T = input.world_to_cam;
  }
};

TEST(ConsistencyTest, ExactDepthsFlagExactlyTheOccludedPixels) {
  const BoxPair pair;
  ConsistencyOptions options;  // nearest sampling, 1% depth, 1 px
  const ConsistencyResult result = CrossViewConsistency(pair.depth, pair.K, pair.T, options);
  ASSERT_EQ(result.consistent.sizes(), torch::IntArrayRef({2, 2, 48, 64}));
  for (int i = 0; i < 2; ++i) {
    const int j = 1 - i;
    const test::SyntheticView& vi = pair.views[i];
    const test::SyntheticView& vj = pair.views[j];
    const torch::Tensor pair_consistent = result.consistent[i][j].contiguous();
    auto consistent = pair_consistent.accessor<float, 2>();
    int true_flags = 0, flags = 0, hits = 0, occluded_in_image = 0, agree = 0, total = 0;
    for (int r = 0; r < 48; ++r) {
      for (int c = 0; c < 64; ++c) {
        // The rendered maps sample pixel centres, the network's internal convention.
        const Eigen::Vector3d X_cam = vi.view.camera.unproject(Eigen::Vector2d(c + 0.5, r + 0.5), vi.depth.at(r, c));
        const Eigen::Vector3d X = vi.view.pose.inverse().apply(X_cam);
        const bool visible = test::IsVisible(pair.scene, vj.view.camera, vj.view.pose, X);
        const Eigen::Vector3d x_j = vj.view.pose.apply(X);
        if (!visible && x_j.z() > 0 && vj.view.camera.InImage(vj.view.camera.project(x_j))) ++occluded_in_image;
        const bool flagged = consistent[r][c] == 0.0f;  // occluded or invalid for the pair
        true_flags += !visible;
        flags += flagged;
        hits += flagged && !visible;
        agree += flagged == !visible;
        ++total;
      }
    }
    ASSERT_GT(occluded_in_image, 40) << "the scene must have real occlusions, not only pixels out of view";
    const double precision = static_cast<double>(hits) / flags;
    const double recall = static_cast<double>(hits) / true_flags;
    std::cout << "view " << i << ": precision " << precision << ", recall " << recall << " (" << flags
              << " flagged, " << true_flags << " truly occluded or out of view, " << occluded_in_image
              << " of them occluded inside the image)" << std::endl;
    EXPECT_GT(precision, 0.93) << "view " << i << ": " << flags << " flagged, " << true_flags << " truly invalid";
    EXPECT_GT(recall, 0.93) << "view " << i << ": " << flags << " flagged, " << true_flags << " truly invalid";
    EXPECT_GT(static_cast<double>(agree) / total, 0.97) << "view " << i;
  }
  // Counts and the filter follow the pair masks.
  EXPECT_TRUE(torch::equal(result.count, result.consistent.sum(1)));
  EXPECT_TRUE(torch::equal(result.valid, (result.count >= 1).to(torch::kFloat)));
}

TEST(ConsistencyTest, WrongNeighbourDepthIsInconsistent) {
  const BoxPair pair;
  const ConsistencyResult exact = CrossViewConsistency(pair.depth, pair.K, pair.T, ConsistencyOptions());
  torch::Tensor wrong = pair.depth.clone();
  wrong[1] *= 1.1;
  const ConsistencyResult perturbed = CrossViewConsistency(wrong, pair.K, pair.T, ConsistencyOptions());
  EXPECT_GT(exact.count[0].mean().item<float>(), 0.5f);
  EXPECT_LT(perturbed.count[0].mean().item<float>(), 0.02f);
  // A looser tau accepts the 10% error again (on the depth test; the pixel test is switched off).
  ConsistencyOptions loose;
  loose.depth_tau = 0.2;
  loose.pixel_tau = 0.0;
  EXPECT_GT(CrossViewConsistency(wrong, pair.K, pair.T, loose).count[0].mean().item<float>(),
            exact.count[0].mean().item<float>() - 0.05f);
}

TEST(ConsistencyTest, BilinearModeIsDifferentiable) {
  const BoxPair pair;
  ConsistencyOptions options;
  options.bilinear = true;
  const torch::Tensor depth = pair.depth.clone().requires_grad_(true);
  const ConsistencyResult result = CrossViewConsistency(depth, pair.K, pair.T, options);
  (result.reprojected_depth * result.consistent).sum().backward();
  ASSERT_TRUE(depth.grad().defined());
  EXPECT_GT(depth.grad()[0].abs().sum().item<float>(), 0.0f);  // through D_i (where it lands in j)
  EXPECT_GT(depth.grad()[1].abs().sum().item<float>(), 0.0f);  // through D_j (what is read there)
  // On exact depths the returned depth equals D_i where consistent.
  const torch::Tensor diff = (result.reprojected_depth[0][1] - pair.depth[0][0]).abs() * result.consistent[0][1];
  EXPECT_LT(diff.max().item<float>(), 0.01f * 7.0f);
}

TEST(ConsistencyTest, PairsSelectTheNeighbours) {
  const BoxPair pair;
  const torch::Tensor pairs = torch::tensor({0.0f, 1.0f, 0.0f, 0.0f}).view({2, 2});
  ConsistencyOptions options;
  const ConsistencyResult result = CrossViewConsistency(pair.depth, pair.K, pair.T, options, pairs);
  EXPECT_GT(result.count[0].sum().item<float>(), 0.0f);
  EXPECT_EQ(result.count[1].sum().item<float>(), 0.0f);
}

}  // namespace
}  // namespace network
}  // namespace mvs2
