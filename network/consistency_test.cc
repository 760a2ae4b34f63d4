#include "network/consistency.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <iostream>

#include <gtest/gtest.h>
#include <torch/torch.h>

#include "core/error.h"
#include "network/geometric_filter.h"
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

// min_triangulation_angle_deg keeps exactly the consistent pixels whose two rays (from each camera centre to
// the point of D_i) meet at least at that angle, computed here on the CPU from the cameras.
TEST(ConsistencyTest, MinTriangulationAngleDropsPixelsSeenAlongAlmostTheSameRay) {
  const BoxPair pair;
  const ConsistencyResult plain = CrossViewConsistency(pair.depth, pair.K, pair.T, ConsistencyOptions());
  const test::SyntheticView& v0 = pair.views[0];
  const Eigen::Vector3d c1 = pair.views[1].view.pose.center();
  const Eigen::Vector3d c0 = v0.view.pose.center();
  const torch::Tensor plain_pair = plain.consistent[0][1].contiguous();
  auto consistent = plain_pair.accessor<float, 2>();
  std::vector<double> angles(48 * 64, -1.0);
  std::vector<double> kept;
  for (int r = 0; r < 48; ++r) {
    for (int c = 0; c < 64; ++c) {
      if (consistent[r][c] == 0.0f) continue;
      const Eigen::Vector3d X =
          v0.view.pose.inverse().apply(v0.view.camera.unproject(Eigen::Vector2d(c + 0.5, r + 0.5), v0.depth.at(r, c)));
      const double angle = std::acos(std::clamp((X - c0).normalized().dot((X - c1).normalized()), -1.0, 1.0)) *
                           180.0 / M_PI;
      angles[r * 64 + c] = angle;
      kept.push_back(angle);
    }
  }
  ASSERT_GT(kept.size(), 500u);
  std::sort(kept.begin(), kept.end());
  ConsistencyOptions options;
  options.min_triangulation_angle_deg = kept[kept.size() / 2];  // about half the consistent pixels stay
  const ConsistencyResult strict = CrossViewConsistency(pair.depth, pair.K, pair.T, options);
  const torch::Tensor strict_pair = strict.consistent[0][1].contiguous();
  auto strict_consistent = strict_pair.accessor<float, 2>();
  int stayed = 0, disagree = 0;
  for (int r = 0; r < 48; ++r) {
    for (int c = 0; c < 64; ++c) {
      const double angle = angles[r * 64 + c];
      const bool expected = angle >= 0.0 && angle >= options.min_triangulation_angle_deg;
      // Pixels within float rounding of the threshold may go either way.
      if (std::abs(angle - options.min_triangulation_angle_deg) < 1e-3) continue;
      disagree += (strict_consistent[r][c] != 0.0f) != expected;
      stayed += strict_consistent[r][c] != 0.0f;
    }
  }
  EXPECT_EQ(disagree, 0);
  EXPECT_GT(stayed, static_cast<int>(kept.size()) / 3);
  EXPECT_LT(stayed, static_cast<int>(kept.size()) * 2 / 3);
  // Beyond every pixel's angle nothing is consistent; 0 is the plain check.
  options.min_triangulation_angle_deg = kept.back() + 1.0;
  EXPECT_EQ(CrossViewConsistency(pair.depth, pair.K, pair.T, options).count.sum().item<float>(), 0.0f);
  options.min_triangulation_angle_deg = 0.0;
  EXPECT_TRUE(torch::equal(CrossViewConsistency(pair.depth, pair.K, pair.T, options).consistent, plain.consistent));
  options.min_triangulation_angle_deg = 181.0;
  EXPECT_THROW(options.Check(), Error);
}

TEST(ConsistencyTest, PairsSelectTheNeighbours) {
  const BoxPair pair;
  const torch::Tensor pairs = torch::tensor({0.0f, 1.0f, 0.0f, 0.0f}).view({2, 2});
  ConsistencyOptions options;
  const ConsistencyResult result = CrossViewConsistency(pair.depth, pair.K, pair.T, options, pairs);
  EXPECT_GT(result.count[0].sum().item<float>(), 0.0f);
  EXPECT_EQ(result.count[1].sum().item<float>(), 0.0f);
}

TEST(ConsistencyTest, TheTorchFreeFilterOfAPairIsTheNearestMode) {
  // ConsistentWithNeighbour (network/geometric_filter.h) against the tensors, on the box pair's depths with
  // up to 2% of noise, so that many pixels lie near each threshold; maps in the dense maps' convention.
  const BoxPair pair;
  std::vector<DepthMap> maps;
  for (int k = 0; k < 2; ++k) {
    DepthMap d = pair.views[k].depth;
    uint32_t state = 12345u + k;
    for (float& z : d.data()) {
      state = state * 1664525u + 1013904223u;
      z *= 1.0f + 0.02f * (static_cast<float>(state >> 8) / 16777216.0f - 0.5f) * 2.0f;
    }
    maps.push_back(d);
  }
  const torch::Tensor depth = torch::stack({MapTensor(maps[0]).unsqueeze(0), MapTensor(maps[1]).unsqueeze(0)});
  const torch::Tensor K = torch::stack({MapConventionIntrinsics(pair.views[0].view.camera),
                                        MapConventionIntrinsics(pair.views[1].view.camera)});
  std::vector<ConsistencyOptions> variants(3);
  variants[1].depth_tau = 0.005;
  variants[1].pixel_tau = 0.5;
  variants[2].pixel_tau = 0.0;
  variants[2].min_triangulation_angle_deg = 12.0;
  for (size_t v = 0; v < variants.size(); ++v) {
    const ConsistencyResult tensors = CrossViewConsistency(depth, K, pair.T, variants[v]);
    for (int i = 0; i < 2; ++i) {
      const int j = 1 - i;
      const Mask loop = ConsistentWithNeighbour(maps[i], pair.views[i].view.camera, pair.views[i].view.pose, maps[j],
                                                pair.views[j].view.camera, pair.views[j].view.pose, variants[v], 2);
      const torch::Tensor expected = tensors.consistent[i][j].contiguous();
      auto e = expected.accessor<float, 2>();
      int agree = 0, consistent = 0;
      for (int r = 0; r < 48; ++r) {
        for (int c = 0; c < 64; ++c) {
          agree += (e[r][c] > 0.5f) == (loop.at(r, c) != 0);
          consistent += loop.at(r, c) != 0;
        }
      }
      // Float tensors against double arithmetic: a pixel exactly at a threshold may fall either way.
      EXPECT_GE(agree, 48 * 64 - 3) << "variant " << v << ", view " << i;
      EXPECT_GT(consistent, 48 * 64 / 8) << "variant " << v << ", view " << i;
      EXPECT_LT(consistent, 48 * 64 * 9 / 10) << "variant " << v << ", view " << i;
    }
  }
  ConsistencyOptions bilinear;
  bilinear.bilinear = true;
  EXPECT_THROW(ConsistentWithNeighbour(maps[0], pair.views[0].view.camera, pair.views[0].view.pose, maps[1],
                                       pair.views[1].view.camera, pair.views[1].view.pose, bilinear, 1),
               Error);
}

}  // namespace
}  // namespace network
}  // namespace mvs2
