#include "network/depth_inference.h"

#include <functional>

#include <gtest/gtest.h>
#include <torch/torch.h>

#include "core/depth_geometry.h"
#include "core/error.h"
#include "network/checkpoint.h"
#include "network/consistency.h"
#include "network/tensor_convert.h"
#include "network/testing_scene.h"
#include "tests/test_util.h"

namespace mvs2 {
namespace network {
namespace {

class DepthInferenceTest : public ::testing::Test {
 protected:
  void SetUp() override {
    torch::manual_seed(8);
    NetworkOptions options;
    options.num_depths = 8;
    options.base_channels = 2;
    options.feature_channels = 4;
    options.guidance_channels = 4;
    options.regularizer_channels = 2;
    options.spn_iterations = 2;
    model_ = MVS2Net(options);
    model_->eval();
    checkpoint_ = dir_ / "net.ckpt";
    SaveCheckpoint(checkpoint_, model_);
    const auto cameras = test::CameraRow(3, 42, 30, 0.8);  // not a multiple of the stride
    for (int k = 0; k < 3; ++k) {
      const test::SyntheticView v =
          test::RenderView(test::BoxScene(), cameras[k].first, cameras[k].second, "v" + std::to_string(k), 3, 7);
      views_.push_back(v.view);
      images_.push_back(v.rgb);
    }
  }

  ::mvs2::test::TempDir dir_;
  MVS2Net model_{nullptr};
  std::string checkpoint_;
  std::vector<View> views_;
  std::vector<RgbImage> images_;
};

TEST_F(DepthInferenceTest, MatchesTheModelAndAppliesTheGeometricFilter) {
  DepthInferenceOptions options;
  options.checkpoint_path = checkpoint_;
  options.num_threads = 1;
  options.filter_depth = false;
  DepthInference inference(options);
  EXPECT_EQ(inference.network_options(), model_->options());
  const std::vector<ViewDepth> results = inference.Run(views_, images_);
  ASSERT_EQ(results.size(), 3u);

  // The same forward pass by hand, on the same 8-bit images, in the dense-map pixel convention.
  NetworkInput input;
  std::vector<torch::Tensor> rgb, K, T;
  for (size_t k = 0; k < 3; ++k) {
    rgb.push_back(ImageTensor(images_[k]));
    K.push_back(MapConventionIntrinsics(views_[k].camera));
    T.push_back(PoseTensor(views_[k].pose));
  }
  input.images = torch::stack(rgb);
  input.K = torch::stack(K);
  input.world_to_cam = torch::stack(T);
  input.depth_min = torch::full({3}, 3.0f);
  input.depth_max = torch::full({3}, 7.0f);
  torch::NoGradGuard no_grad;
  const NetworkOutput out = model_->forward(input);
  const ConsistencyResult consistency =
      CrossViewConsistency(out.depth, input.K, input.world_to_cam, ConsistencyOptions());
  for (size_t k = 0; k < 3; ++k) {
    const ViewDepth& r = results[k];
    ASSERT_EQ(r.depth.width(), 42);
    ASSERT_EQ(r.depth.height(), 30);
    EXPECT_TRUE(torch::allclose(MapTensor(r.depth), out.depth[k][0], 1e-5, 1e-5)) << "view " << k;
    EXPECT_TRUE(torch::allclose(MapTensor(r.confidence), out.confidence[k][0], 1e-5, 1e-5)) << "view " << k;
    EXPECT_TRUE(torch::equal(MapTensor(r.consistent_views), consistency.count[k])) << "view " << k;
    for (int row = 0; row < 30; ++row)
      for (int col = 0; col < 42; ++col)
        ASSERT_EQ(r.valid.at(row, col) != 0, r.consistent_views.at(row, col) >= 1.0f) << row << " " << col;
  }

  // With the filter on, the depth is kept exactly where the mask says so.
  options.filter_depth = true;
  DepthInference filtering(options);
  const std::vector<ViewDepth> filtered = filtering.Run(views_, images_);
  for (size_t k = 0; k < 3; ++k) {
    for (int row = 0; row < 30; ++row)
      for (int col = 0; col < 42; ++col) {
        const float expected = results[k].valid.at(row, col) ? results[k].depth.at(row, col) : 0.0f;
        ASSERT_EQ(filtered[k].depth.at(row, col), expected);
      }
  }
}

TEST_F(DepthInferenceTest, BadRequestsAreErrors) {
  DepthInferenceOptions options;
  EXPECT_THROW(DepthInference{options}, Error);  // no checkpoint
  options.checkpoint_path = checkpoint_;
  options.device = "cuda";
  if (!torch::cuda::is_available()) {
    EXPECT_THROW(DepthInference{options}, Error);
  }
  options.device = "cpu";
  DepthInference inference(options);
  std::vector<View> views = views_;
  views[1].depth_max = 0.0;
  try {
    inference.Run(views, images_);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("'v1'"), std::string::npos) << e.what();
  }
  std::vector<RgbImage> images = images_;
  images[2].Resize(40, 30);
  EXPECT_THROW(inference.Run(views_, images), Error);
  EXPECT_THROW(inference.Run({views_[0]}, {images_[0]}), Error);
}

TEST(MapConventionTest, NetworkPixelCentresAreTheMapsSamplePoints) {
  // The network samples its pixel (col, row) at K-point (col + 0.5, row + 0.5); with the shifted K that ray must
  // be the camera's ray through the point a dense map's pixel (row, col) stands for.
  const Camera camera = Camera::Pinhole(40, 30, 50.0, 52.0, 20.3, 14.6);
  const torch::Tensor K = MapConventionIntrinsics(camera).to(torch::kDouble);
  for (const auto& rc : std::vector<std::pair<int, int>>{{0, 0}, {7, 3}, {29, 39}}) {
    const torch::Tensor p = torch::tensor({rc.second + 0.5, rc.first + 0.5, 1.0}, torch::kDouble);
    const torch::Tensor ray = torch::matmul(torch::inverse(K), p);
    const Eigen::Vector3d expected = camera.ray(MapPixelToImagePoint(rc.first, rc.second));
    for (int a = 0; a < 3; ++a) EXPECT_NEAR(ray[a].item<double>(), expected[a], 1e-6) << rc.first << " " << rc.second;
  }
}

TEST_F(DepthInferenceTest, AnotherPlaneCountKeepsTheWeights) {
  DepthInferenceOptions options;
  options.checkpoint_path = checkpoint_;
  options.num_depths = 16;
  DepthInference inference(options);
  EXPECT_EQ(inference.network_options().num_depths, 16);
  const std::vector<ViewDepth> results = inference.Run(views_, images_);
  EXPECT_EQ(results[0].depth.width(), 42);
}

}  // namespace
}  // namespace network
}  // namespace mvs2
