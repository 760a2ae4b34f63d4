// Camera intrinsics with COLMAP's camera models.
//
// Pixel convention (COLMAP): the top-left corner of the image is (0, 0), so the centre of pixel (col, row)
// is (col + 0.5, row + 0.5). Camera frame: +X right, +Y down, +Z forward.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

namespace mvs2 {

// COLMAP's model ids (sensor/models.h). The values are part of the binary file format.
enum class CameraModelId : int {
  kSimplePinhole = 0,
  kPinhole = 1,
  kSimpleRadial = 2,
  kRadial = 3,
  kOpenCV = 4,
  kOpenCVFisheye = 5,
  kFullOpenCV = 6,
  kFOV = 7,
  kSimpleRadialFisheye = 8,
  kRadialFisheye = 9,
  kThinPrismFisheye = 10,
};

struct CameraModelInfo {
  CameraModelId id;
  const char* name;                      // "PINHOLE", as in cameras.txt
  std::vector<const char*> param_names;  // in file order, e.g. {"fx", "fy", "cx", "cy"}
  std::vector<int> focal_indices;        // indices of the focal length(s) in the parameter list
  std::vector<int> principal_indices;    // indices of cx, cy
};

// All models known to this build, in id order.
const std::vector<CameraModelInfo>& CameraModels();
// Throws mvs2::Error naming the id when it is not a known model (e.g. ids 11+ of newer COLMAP).
const CameraModelInfo& CameraModelById(int model_id);
// Throws mvs2::Error naming the string when it is not a known model name.
const CameraModelInfo& CameraModelByName(const std::string& name);
bool IsKnownCameraModelId(int model_id);

class Camera {
 public:
  Camera() = default;
  // Throws when the parameter count does not match the model or a size or parameter is not finite/positive.
  Camera(CameraModelId model, int width, int height, std::vector<double> params);
  static Camera Pinhole(int width, int height, double fx, double fy, double cx, double cy);
  static Camera FromK(int width, int height, const Eigen::Matrix3d& K);

  CameraModelId model() const { return model_; }
  const CameraModelInfo& model_info() const { return CameraModelById(static_cast<int>(model_)); }
  int width() const { return width_; }
  int height() const { return height_; }
  const std::vector<double>& params() const { return params_; }

  double fx() const;
  double fy() const;
  double cx() const;
  double cy() const;

  // SIMPLE_PINHOLE and PINHOLE: no distortion, so projection is K alone. The dense workspace is always PINHOLE.
  bool IsPinholeFamily() const;
  // 3x3 calibration matrix from the focal lengths and principal point (distortion, if any, is not in it).
  Eigen::Matrix3d K() const;

  // Camera-frame point to pixel coordinates (corner convention). Requires a pinhole-family model and z > 0.
  Eigen::Vector2d project(const Eigen::Vector3d& point_cam) const;
  // Pixel coordinates and z-depth to the camera-frame point; the inverse of project().
  Eigen::Vector3d unproject(const Eigen::Vector2d& pixel, double depth) const;
  // Pixel coordinates to the ray direction with z = 1.
  Eigen::Vector3d ray(const Eigen::Vector2d& pixel) const;
  // True when the pixel coordinates fall inside [0, width) x [0, height).
  bool InImage(const Eigen::Vector2d& pixel) const;

  // The same camera for an image resized to new_width x new_height: focal lengths and principal point scale
  // with the image (x' = x * new_width / width under the corner convention); distortion is unchanged.
  Camera scaled(int new_width, int new_height) const;
  // Scaled so that max(width, height) <= max_size, rounding sizes as COLMAP does; unchanged when it fits.
  Camera scaled_to_max_size(int max_size) const;

  bool operator==(const Camera& other) const;
  bool operator!=(const Camera& other) const { return !(*this == other); }

  // "PINHOLE 640x480 [fx, fy, cx, cy]" for logs and errors.
  std::string ToString() const;

 private:
  void CheckPinholeFamily(const char* what) const;

  CameraModelId model_ = CameraModelId::kPinhole;
  int width_ = 0;
  int height_ = 0;
  std::vector<double> params_;
};

}  // namespace mvs2
