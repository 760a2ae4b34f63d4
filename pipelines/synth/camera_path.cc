#include "pipelines/synth/camera_path.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"

namespace mvs2 {
namespace synth {

namespace {
constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = kPi / 180.0;
}  // namespace

void CameraPathSpec::Check() const {
  MVS2_CHECK(std::find(CameraPathKinds().begin(), CameraPathKinds().end(), kind) != CameraPathKinds().end(),
             "camera path: unknown kind '" << kind << "' (ring, hemisphere, forward, street)");
  MVS2_CHECK(street_step >= 0, "camera path: street_step must be 0 (automatic) or positive, got " << street_step);
  MVS2_CHECK(num_views >= 2, "camera path: num_views must be at least 2, got " << num_views);
  MVS2_CHECK(distance > 0, "camera path: distance must be positive, got " << distance);
  MVS2_CHECK(elevation_deg > -80 && elevation_deg < 80, "camera path: elevation_deg must be in (-80, 80), got " << elevation_deg);
  MVS2_CHECK(min_elevation_deg >= 0 && min_elevation_deg < max_elevation_deg && max_elevation_deg < 85,
             "camera path: need 0 <= min_elevation_deg < max_elevation_deg < 85, got " << min_elevation_deg << ", "
                                                                                    << max_elevation_deg);
}

double CameraPathSpec::StreetStep() const { return street_step > 0 ? street_step : 0.12 * distance; }

const std::vector<std::string>& CameraPathKinds() {
  static const std::vector<std::string> kinds = {"ring", "hemisphere", "forward", "street"};
  return kinds;
}

std::vector<Pose> MakeCameraPath(const CameraPathSpec& spec) {
  spec.Check();
  std::vector<Pose> poses;
  const Eigen::Vector3d up = Eigen::Vector3d::UnitZ();
  const int n = spec.num_views;
  // Component-wise (GCC 12 warns falsely about Eigen temporaries in the vector form).
  auto on_sphere = [&](double azimuth, double elevation, double distance) {
    Eigen::Vector3d eye = spec.target;
    eye.x() += distance * std::cos(elevation) * std::cos(azimuth);
    eye.y() += distance * std::cos(elevation) * std::sin(azimuth);
    eye.z() += distance * std::sin(elevation);
    return eye;
  };
  if (spec.kind == "ring") {
    for (int i = 0; i < n; ++i) {
      const Eigen::Vector3d eye = on_sphere(2 * kPi * i / n - kPi / 2, spec.elevation_deg * kDeg, spec.distance);
      poses.push_back(Pose::LookAt(eye, spec.target, up));
    }
  } else if (spec.kind == "hemisphere") {
    const double golden = kPi * (3.0 - std::sqrt(5.0));
    const double s0 = std::sin(spec.min_elevation_deg * kDeg), s1 = std::sin(spec.max_elevation_deg * kDeg);
    for (int i = 0; i < n; ++i) {
      const double elevation = std::asin(s0 + (s1 - s0) * (i + 0.5) / n);
      const Eigen::Vector3d eye = on_sphere(golden * i - kPi / 2, elevation, spec.distance);
      poses.push_back(Pose::LookAt(eye, spec.target, up));
    }
  } else if (spec.kind == "street") {
    const double step = spec.StreetStep(), elevation = spec.elevation_deg * kDeg;
    for (int i = 0; i < n; ++i) {
      Eigen::Vector3d look_at = spec.target;
      look_at.x() += step * (i - 0.5 * (n - 1));
      Eigen::Vector3d eye = look_at;
      eye.y() -= spec.distance * std::cos(elevation);
      eye.z() += spec.distance * std::sin(elevation);
      poses.push_back(Pose::LookAt(eye, look_at, up));
    }
  } else {
    // From 1.35x to 0.75x the distance along the -Y direction, at the ring's elevation, swaying sideways so
    // that consecutive views have a baseline across the viewing direction too.
    for (int i = 0; i < n; ++i) {
      const double s = n == 1 ? 0.5 : static_cast<double>(i) / (n - 1);
      const double distance = spec.distance * (1.35 - 0.6 * s);
      const double sway = 0.08 * spec.distance * std::sin(2 * kPi * s);
      const double elevation = spec.elevation_deg * kDeg;
      Eigen::Vector3d eye = spec.target;
      eye.x() += sway;
      eye.y() -= distance * std::cos(elevation);
      eye.z() += distance * std::sin(elevation);
      poses.push_back(Pose::LookAt(eye, spec.target, up));
    }
  }
  return poses;
}

}  // namespace synth
}  // namespace mvs2
