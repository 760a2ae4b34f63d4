// Camera paths: a ring, a hemisphere and a forward-moving sequence around a target, all looking at it, and a
// street, a line of cameras looking sideways at a long scene. The image's up is along world +Z.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/pose.h"

namespace mvs2 {
namespace synth {

struct CameraPathSpec {
  // "ring" (constant elevation, evenly spaced azimuths), "hemisphere" (a Fibonacci spiral between
  // min and max elevation), "forward" (moving towards the target along a line, gently swaying sideways) or
  // "street" (a line along +X through the point `distance` in front of the target and above it at `elevation`,
  // centred on it, every camera looking sideways (+Y, down by the elevation) at the point of the line through the
  // target straight across: a street survey or a facade capture, where each part of the scene is seen only by
  // the cameras near it).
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
  // Street: the distance between consecutive cameras; 0 = 0.12 x `distance` (about 9 views see each point at
  // the target's distance with a 55 degree field of view). Fixed, so that more views make a longer street.
  double street_step = 0.0;
  void Check() const;
  // The street's step (street_step, or its automatic value) and the length of the line of cameras.
  double StreetStep() const;
  double StreetLength() const { return StreetStep() * (num_views - 1); }
};

const std::vector<std::string>& CameraPathKinds();
std::vector<Pose> MakeCameraPath(const CameraPathSpec& spec);

}  // namespace synth
}  // namespace mvs2
