// Test-only: tiny analytic scenes (textured planes and boxes) rendered into pinhole views with exact depth,
// for the network's tests. Not part of mvs2_network.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>
#include <torch/types.h>

#include "core/camera.h"
#include "core/image.h"
#include "core/map.h"
#include "core/pose.h"
#include "core/view.h"
#include "network/model.h"

namespace mvs2 {
namespace network {
namespace test {

struct ScenePlane {
  Eigen::Vector3d normal;  // normal . X = offset
  double offset = 0.0;
};

struct SceneBox {
  Eigen::Vector3d min, max;  // axis-aligned
};

struct SyntheticScene {
  std::vector<ScenePlane> planes;
  std::vector<SceneBox> boxes;
  // Texture frequency scale: 1 gives periods of roughly 0.7 to 1.3 world units.
  double texture_scale = 1.0;

  // Smallest t > 1e-9 with origin + t * direction on a surface; false when the ray hits nothing.
  bool Intersect(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction, double* t) const;
  // Smooth procedural RGB texture in [0, 1], a function of the world point.
  Eigen::Vector3d Colour(const Eigen::Vector3d& X) const;
};

struct SyntheticView {
  View view;
  torch::Tensor image;  // (3, H, W) float, exact colours (not quantised)
  RgbImage rgb;         // the same, quantised to 8 bits
  DepthMap depth;       // exact z-depth at pixel centres; 0 where the ray hits nothing
};

// Renders the scene at every pixel centre.
SyntheticView RenderView(const SyntheticScene& scene, const Camera& camera, const Pose& pose,
                         const std::string& name, double depth_min, double depth_max);

// True when the world point X lies in front of the camera, inside its image and is the first surface along
// the camera's ray through it (relative tolerance 1e-6).
bool IsVisible(const SyntheticScene& scene, const Camera& camera, const Pose& pose, const Eigen::Vector3d& X);

// A slanted textured plane in front of cameras looking down +Z.
SyntheticScene SlantedPlaneScene();
// A box floating in front of a fronto-parallel plane: real occlusions between side-by-side cameras.
SyntheticScene BoxScene();

// num_views cameras of width x height, centres spread along X by `baseline`, looking at (0, 0, 5).
std::vector<std::pair<Camera, Pose>> CameraRow(int num_views, int width, int height, double baseline);

// The group as network input (exact float images); optionally the exact depths (N, 1, H, W).
NetworkInput MakeInput(const std::vector<SyntheticView>& views);
torch::Tensor DepthTensor(const std::vector<SyntheticView>& views);

}  // namespace test
}  // namespace network
}  // namespace mvs2
