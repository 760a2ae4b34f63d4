#include "network/testing_scene.h"

#include <cmath>
#include <limits>

#include <torch/torch.h>

#include "network/tensor_convert.h"

namespace mvs2 {
namespace network {
namespace test {

bool SyntheticScene::Intersect(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction, double* t) const {
  double best = std::numeric_limits<double>::infinity();
  for (const ScenePlane& plane : planes) {
    const double denom = plane.normal.dot(direction);
    if (std::abs(denom) < 1e-12) continue;
    const double s = (plane.offset - plane.normal.dot(origin)) / denom;
    if (s > 1e-9 && s < best) best = s;
  }
  for (const SceneBox& box : boxes) {
    double t0 = -std::numeric_limits<double>::infinity(), t1 = std::numeric_limits<double>::infinity();
    bool miss = false;
    for (int a = 0; a < 3 && !miss; ++a) {
      if (std::abs(direction[a]) < 1e-12) {
        if (origin[a] < box.min[a] || origin[a] > box.max[a]) miss = true;
        continue;
      }
      double lo = (box.min[a] - origin[a]) / direction[a];
      double hi = (box.max[a] - origin[a]) / direction[a];
      if (lo > hi) std::swap(lo, hi);
      t0 = std::max(t0, lo);
      t1 = std::min(t1, hi);
    }
    if (miss || t0 > t1) continue;
    const double s = t0 > 1e-9 ? t0 : t1;
    if (s > 1e-9 && s < best) best = s;
  }
  if (!std::isfinite(best)) return false;
  *t = best;
  return true;
}

Eigen::Vector3d SyntheticScene::Colour(const Eigen::Vector3d& X) const {
  const Eigen::Vector3d f1 = texture_scale * Eigen::Vector3d(5.1, 1.3, 2.9);
  const Eigen::Vector3d f2 = texture_scale * Eigen::Vector3d(-2.2, 6.1, 1.7);
  const Eigen::Vector3d f3 = texture_scale * Eigen::Vector3d(3.7, -3.9, 4.3);
  Eigen::Vector3d c;
  for (int ch = 0; ch < 3; ++ch) {
    c[ch] = 0.5 + 0.2 * std::sin(f1.dot(X) + 1.1 * ch) + 0.15 * std::sin(f2.dot(X) + 2.3 * ch + 0.4) +
            0.1 * std::sin(f3.dot(X) + 0.7 * ch + 1.9);
  }
  return c;
}

SyntheticView RenderView(const SyntheticScene& scene, const Camera& camera, const Pose& pose,
                         const std::string& name, double depth_min, double depth_max) {
  const int W = camera.width(), H = camera.height();
  SyntheticView out;
  out.view.name = name;
  out.view.camera = camera;
  out.view.pose = pose;
  out.view.depth_min = depth_min;
  out.view.depth_max = depth_max;
  out.image = torch::zeros({3, H, W}, torch::kFloat);
  out.rgb.Resize(W, H);
  out.depth.Resize(W, H);
  const Eigen::Matrix3d R_wc = pose.R().transpose();
  const Eigen::Vector3d centre = pose.center();
  auto image = out.image.accessor<float, 3>();
  for (int r = 0; r < H; ++r) {
    for (int c = 0; c < W; ++c) {
      const Eigen::Vector3d ray_cam = camera.ray(Eigen::Vector2d(c + 0.5, r + 0.5));  // z = 1
      double t = 0.0;
      if (!scene.Intersect(centre, R_wc * ray_cam, &t)) continue;
      const Eigen::Vector3d X = centre + t * (R_wc * ray_cam);
      out.depth.at(r, c) = static_cast<float>(t);  // the ray has z = 1 in the camera, so t is the z-depth
      const Eigen::Vector3d colour = scene.Colour(X);
      for (int ch = 0; ch < 3; ++ch) {
        image[ch][r][c] = static_cast<float>(colour[ch]);
        out.rgb.at(r, c, ch) = static_cast<uint8_t>(std::lround(std::min(1.0, std::max(0.0, colour[ch])) * 255.0));
      }
    }
  }
  return out;
}

bool IsVisible(const SyntheticScene& scene, const Camera& camera, const Pose& pose, const Eigen::Vector3d& X) {
  const Eigen::Vector3d x_cam = pose.apply(X);
  if (x_cam.z() <= 1e-9) return false;
  if (!camera.InImage(camera.project(x_cam))) return false;
  const Eigen::Vector3d centre = pose.center();
  const Eigen::Vector3d direction = (X - centre) / x_cam.z();  // z = 1 in the camera, so t is a z-depth
  double t = 0.0;
  if (!scene.Intersect(centre, direction, &t)) return false;
  return t >= x_cam.z() * (1.0 - 1e-6);
}

SyntheticScene SlantedPlaneScene() {
  SyntheticScene scene;
  const Eigen::Vector3d n = Eigen::Vector3d(0.35, -0.2, 1.0).normalized();
  scene.planes.push_back({n, n.dot(Eigen::Vector3d(0.0, 0.0, 4.6))});
  return scene;
}

SyntheticScene BoxScene() {
  SyntheticScene scene;
  scene.planes.push_back({Eigen::Vector3d(0, 0, 1), 6.0});
  scene.boxes.push_back({Eigen::Vector3d(-0.6, -0.5, 3.6), Eigen::Vector3d(0.5, 0.6, 4.4)});
  return scene;
}

std::vector<std::pair<Camera, Pose>> CameraRow(int num_views, int width, int height, double baseline) {
  std::vector<std::pair<Camera, Pose>> cameras;
  const double f = 0.95 * width;
  for (int k = 0; k < num_views; ++k) {
    const double x = num_views == 1 ? 0.0 : baseline * (k - 0.5 * (num_views - 1));
    const double y = 0.1 * (k % 2);
    const Pose pose = Pose::LookAt(Eigen::Vector3d(x, y, 0.0), Eigen::Vector3d(0, 0, 5), Eigen::Vector3d(0, -1, 0));
    cameras.emplace_back(Camera::Pinhole(width, height, f, f, 0.5 * width + 0.3 * k, 0.5 * height - 0.2 * k), pose);
  }
  return cameras;
}

NetworkInput MakeInput(const std::vector<SyntheticView>& views) {
  std::vector<torch::Tensor> images, K, T;
  std::vector<float> lo, hi;
  for (const SyntheticView& v : views) {
    images.push_back(v.image);
    K.push_back(IntrinsicsTensor(v.view.camera));
    T.push_back(PoseTensor(v.view.pose));
    lo.push_back(static_cast<float>(v.view.depth_min));
    hi.push_back(static_cast<float>(v.view.depth_max));
  }
  NetworkInput input;
  input.images = torch::stack(images);
  input.K = torch::stack(K);
  input.world_to_cam = torch::stack(T);
  input.depth_min = torch::tensor(lo);
  input.depth_max = torch::tensor(hi);
  return input;
}

torch::Tensor DepthTensor(const std::vector<SyntheticView>& views) {
  std::vector<torch::Tensor> depths;
  for (const SyntheticView& v : views) depths.push_back(MapTensor(v.depth).unsqueeze(0));
  return torch::stack(depths);
}

}  // namespace test
}  // namespace network
}  // namespace mvs2
