#include "network/homography.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include "network/tensor_convert.h"
#include "network/testing_scene.h"

namespace mvs2 {
namespace network {
namespace {

torch::Tensor K100() {
  return torch::tensor({100.0f, 0.0f, 32.0f, 0.0f, 100.0f, 24.0f, 0.0f, 0.0f, 1.0f}).view({3, 3});
}

TEST(HomographyTest, WarpingAViewIntoItselfIsTheIdentity) {
  torch::manual_seed(1);
  const torch::Tensor features = torch::randn({2, 5, 12, 16});
  const torch::Tensor K = ScaleIntrinsics(K100(), 0.25, 0.25);
  const torch::Tensor planes = torch::tensor({1.0f, 2.5f, 7.0f});
  torch::Tensor warped, valid;
  WarpOntoPlanes(features, K, K.unsqueeze(0).expand({2, 3, 3}), torch::eye(3).unsqueeze(0).expand({2, 3, 3}),
                 torch::zeros({2, 3}), planes, 12, 16, &warped, &valid);
  ASSERT_EQ(warped.sizes(), torch::IntArrayRef({2, 5, 3, 12, 16}));
  for (int64_t d = 0; d < 3; ++d) {
    EXPECT_TRUE(torch::allclose(warped.select(2, d), features, 1e-5, 1e-5)) << "plane " << d;
  }
  EXPECT_EQ(valid.min().item<float>(), 1.0f);
}

TEST(HomographyTest, PlaneSweepMatchesHandComputedPixels) {
  // Source camera 0.1 to the right of the reference (x_src = x_ref + t, t = (-0.1, 0, 0)).
  // Reference pixel (col 10, row 5), centre (10.5, 5.5), at depth 2: X = 2 * (-0.215, -0.185, 1) =
  // (-0.43, -0.37, 2); in the source (-0.53, -0.37, 2), i.e. x = 100 * -0.53 / 2 + 32 = 5.5, y = 5.5: exactly
  // the centre of source pixel (5, 5). At depth 4: X = (-0.86, -0.74, 4) -> (-0.96, -0.74, 4), x = 8.0,
  // y = 5.5: halfway between source pixels (7, 5) and (8, 5).
  torch::manual_seed(2);
  const torch::Tensor src = torch::rand({1, 2, 48, 64});
  torch::Tensor warped, valid;
  WarpOntoPlanes(src, K100(), K100().unsqueeze(0), torch::eye(3).unsqueeze(0), torch::tensor({{-0.1f, 0.0f, 0.0f}}),
                 torch::tensor({2.0f, 4.0f}), 48, 64, &warped, &valid);
  for (int64_t c = 0; c < 2; ++c) {
    EXPECT_NEAR(warped[0][c][0][5][10].item<float>(), src[0][c][5][5].item<float>(), 1e-5);
    EXPECT_NEAR(warped[0][c][1][5][10].item<float>(),
                0.5f * (src[0][c][5][7].item<float>() + src[0][c][5][8].item<float>()), 1e-5);
  }
  EXPECT_EQ(valid[0][0][5][10].item<float>(), 1.0f);
  // Reference pixel (0, 5) at depth 2 lands at x = 0.5 - 5 = -4.5: outside, so zero and invalid.
  EXPECT_EQ(valid[0][0][5][0].item<float>(), 0.0f);
  EXPECT_EQ(warped[0][0][0][5][0].item<float>(), 0.0f);
}

TEST(HomographyTest, ExactDepthReproducesTheReferenceImage) {
  const test::SyntheticScene scene = test::SlantedPlaneScene();
  const auto cameras = test::CameraRow(2, 64, 48, 0.8);
  const test::SyntheticView ref = test::RenderView(scene, cameras[0].first, cameras[0].second, "ref", 3, 8);
  const test::SyntheticView src = test::RenderView(scene, cameras[1].first, cameras[1].second, "src", 3, 8);
  torch::Tensor R, t;
  RelativePoses(PoseTensor(ref.view.pose), PoseTensor(src.view.pose).unsqueeze(0), &R, &t);
  const torch::Tensor depth = MapTensor(ref.depth).view({1, 1, 48, 64});
  ASSERT_GT(depth.min().item<float>(), 0.0f);
  auto error_with = [&](double scale, double* visible) {
    torch::Tensor warped, valid;
    WarpWithDepth(src.image.unsqueeze(0), depth * scale, IntrinsicsTensor(ref.view.camera).unsqueeze(0),
                  IntrinsicsTensor(src.view.camera).unsqueeze(0), R, t, &warped, &valid);
    *visible = valid.mean().item<double>();
    const torch::Tensor error = (warped - ref.image.unsqueeze(0)).abs().mean(1, true);
    return ((error * valid).sum() / valid.sum()).item<double>();
  };
  double visible = 0.0, visible_wrong = 0.0;
  const double exact = error_with(1.0, &visible);
  const double wrong = error_with(1.15, &visible_wrong);
  EXPECT_GT(visible, 0.6);
  EXPECT_LT(exact, 0.01);
  EXPECT_GT(wrong, 5.0 * exact);
}

TEST(HomographyTest, PointsBehindTheSourceAreInvalid) {
  // A source camera facing the other way sees nothing of the reference's planes.
  const torch::Tensor R = torch::diag(torch::tensor({-1.0f, 1.0f, -1.0f})).unsqueeze(0);
  torch::Tensor warped, valid;
  WarpOntoPlanes(torch::ones({1, 1, 48, 64}), K100(), K100().unsqueeze(0), R, torch::zeros({1, 3}),
                 torch::tensor({1.0f, 3.0f}), 48, 64, &warped, &valid);
  EXPECT_EQ(valid.max().item<float>(), 0.0f);
  EXPECT_EQ(warped.abs().max().item<float>(), 0.0f);
}

}  // namespace
}  // namespace network
}  // namespace mvs2
