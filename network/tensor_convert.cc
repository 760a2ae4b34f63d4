#include "network/tensor_convert.h"

#include <cstring>

#include "core/depth_geometry.h"
#include "core/error.h"

namespace mvs2 {
namespace network {

torch::Tensor IntrinsicsTensor(const Camera& camera) {
  MVS2_CHECK(camera.IsPinholeFamily(), "the network needs undistorted pinhole cameras, got " << camera.ToString());
  const Eigen::Matrix3d K = camera.K();
  torch::Tensor out = torch::empty({3, 3}, torch::kFloat);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) out[r][c] = static_cast<float>(K(r, c));
  return out;
}

torch::Tensor MapConventionIntrinsics(const Camera& camera) {
  torch::Tensor K = IntrinsicsTensor(camera);
  const float shift = static_cast<float>(0.5 - kMapPixelOffset);
  K[0][2] += shift;
  K[1][2] += shift;
  return K;
}

torch::Tensor PoseTensor(const Pose& pose) {
  const Matrix3x4d P = pose.matrix();
  torch::Tensor out = torch::eye(4, torch::kFloat);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 4; ++c) out[r][c] = static_cast<float>(P(r, c));
  return out;
}

torch::Tensor ImageTensor(const RgbImage& image) {
  const torch::Tensor hwc = torch::from_blob(const_cast<uint8_t*>(image.data().data()),
                                             {image.height(), image.width(), 3}, torch::kUInt8);
  return hwc.permute({2, 0, 1}).to(torch::kFloat).div(255.0).contiguous();
}

DepthMap TensorToMap(const torch::Tensor& map) {
  const torch::Tensor m = map.dim() == 3 ? map.squeeze(0) : map;
  MVS2_CHECK(m.dim() == 2, "TensorToMap: expected (H, W) or (1, H, W), got " << map.sizes());
  const torch::Tensor cpu = m.detach().to(torch::kCPU, torch::kFloat).contiguous();
  DepthMap out(static_cast<int>(cpu.size(1)), static_cast<int>(cpu.size(0)));
  std::memcpy(out.data().data(), cpu.data_ptr<float>(), out.data().size() * sizeof(float));
  return out;
}

torch::Tensor MapTensor(const DepthMap& map) {
  return torch::from_blob(const_cast<float*>(map.data().data()), {map.height(), map.width()}, torch::kFloat).clone();
}

}  // namespace network
}  // namespace mvs2
