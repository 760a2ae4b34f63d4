// Camera paths around a target: a ring, a hemisphere and a forward-moving sequence. All cameras look at the
// target with the image's up along world +Z, so the main object is always in view.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/pose.h"

namespace mvs2 {
namespace synth {

struct CameraPathSpec {
  // "ring" (constant elevation, evenly spaced azimuths), "hemisphere" (a Fibonacci spiral between
  // min and max elevation) or "forward" (moving towards the target along a line, gently swaying sideways).
  std::string kind = "ring";
  int num_views = 16;
  Eigen::Vector3d target = Eigen::Vector3d::Zero();
  // Distance from the target (for "forward", the distance at the middle of the sequence).
  double distance = 5.0;
  // Elevation of the ring (degrees above the horizontal through the target).
  double elevation_deg = 25.0;
  // Elevation range of the hemisphere.
  double min_elevation_deg = 15.0;
  double max_elevation_deg = 65.0;
  void Check() const;
};

const std::vector<std::string>& CameraPathKinds();
std::vector<Pose> MakeCameraPath(const CameraPathSpec& spec);

}  // namespace synth
}  // namespace mvs2
