#include "core/camera.h"

#include <cmath>
#include <sstream>

#include "core/error.h"

namespace mvs2 {

const std::vector<CameraModelInfo>& CameraModels() {
  // Parameter lists and the focal/principal indices follow COLMAP's sensor/models.h.
  static const std::vector<CameraModelInfo> kModels = {
      {CameraModelId::kSimplePinhole, "SIMPLE_PINHOLE", {"f", "cx", "cy"}, {0}, {1, 2}},
      {CameraModelId::kPinhole, "PINHOLE", {"fx", "fy", "cx", "cy"}, {0, 1}, {2, 3}},
      {CameraModelId::kSimpleRadial, "SIMPLE_RADIAL", {"f", "cx", "cy", "k"}, {0}, {1, 2}},
      {CameraModelId::kRadial, "RADIAL", {"f", "cx", "cy", "k1", "k2"}, {0}, {1, 2}},
      {CameraModelId::kOpenCV, "OPENCV", {"fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2"}, {0, 1}, {2, 3}},
      {CameraModelId::kOpenCVFisheye, "OPENCV_FISHEYE", {"fx", "fy", "cx", "cy", "k1", "k2", "k3", "k4"},
       {0, 1}, {2, 3}},
      {CameraModelId::kFullOpenCV, "FULL_OPENCV",
       {"fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6"}, {0, 1}, {2, 3}},
      {CameraModelId::kFOV, "FOV", {"fx", "fy", "cx", "cy", "omega"}, {0, 1}, {2, 3}},
      {CameraModelId::kSimpleRadialFisheye, "SIMPLE_RADIAL_FISHEYE", {"f", "cx", "cy", "k"}, {0}, {1, 2}},
      {CameraModelId::kRadialFisheye, "RADIAL_FISHEYE", {"f", "cx", "cy", "k1", "k2"}, {0}, {1, 2}},
      {CameraModelId::kThinPrismFisheye, "THIN_PRISM_FISHEYE",
       {"fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3", "k4", "sx1", "sy1"}, {0, 1}, {2, 3}},
  };
  return kModels;
}

bool IsKnownCameraModelId(int model_id) {
  return model_id >= 0 && model_id < static_cast<int>(CameraModels().size());
}

const CameraModelInfo& CameraModelById(int model_id) {
  MVS2_CHECK(IsKnownCameraModelId(model_id),
             "unknown camera model id " << model_id << " (known: 0-" << CameraModels().size() - 1
                                        << ", SIMPLE_PINHOLE to THIN_PRISM_FISHEYE)");
  return CameraModels()[model_id];
}

const CameraModelInfo& CameraModelByName(const std::string& name) {
  for (const CameraModelInfo& info : CameraModels()) {
    if (name == info.name) return info;
  }
  MVS2_THROW("unknown camera model name '" << name << "'");
}

Camera::Camera(CameraModelId model, int width, int height, std::vector<double> params)
    : model_(model), width_(width), height_(height), params_(std::move(params)) {
  const CameraModelInfo& info = CameraModelById(static_cast<int>(model));
  MVS2_CHECK(width > 0 && height > 0,
             "camera " << info.name << ": image size must be positive, got " << width << "x" << height);
  MVS2_CHECK_EQ(params_.size(), info.param_names.size(),
                "camera " << info.name << ": wrong number of parameters");
  for (size_t i = 0; i < params_.size(); ++i) {
    MVS2_CHECK(std::isfinite(params_[i]),
               "camera " << info.name << ": parameter " << info.param_names[i] << " is " << params_[i]);
  }
  for (int i : info.focal_indices) {
    MVS2_CHECK(params_[i] > 0, "camera " << info.name << ": focal length " << info.param_names[i]
                                         << " must be positive, got " << params_[i]);
  }
}

Camera Camera::Pinhole(int width, int height, double fx, double fy, double cx, double cy) {
  return Camera(CameraModelId::kPinhole, width, height, {fx, fy, cx, cy});
}

Camera Camera::FromK(int width, int height, const Eigen::Matrix3d& K) {
  MVS2_CHECK(std::abs(K(0, 1)) < 1e-9 * std::abs(K(0, 0)) && K(1, 0) == 0 && K(2, 0) == 0 && K(2, 1) == 0 &&
                 std::abs(K(2, 2) - 1) < 1e-12,
             "calibration matrix is not a PINHOLE K (no skew, last row 0 0 1): [" << K.row(0) << "; " << K.row(1)
                                                                                  << "; " << K.row(2) << "]");
  return Pinhole(width, height, K(0, 0), K(1, 1), K(0, 2), K(1, 2));
}

double Camera::fx() const { return params_.at(model_info().focal_indices.front()); }
double Camera::fy() const { return params_.at(model_info().focal_indices.back()); }
double Camera::cx() const { return params_.at(model_info().principal_indices[0]); }
double Camera::cy() const { return params_.at(model_info().principal_indices[1]); }

bool Camera::IsPinholeFamily() const {
  return model_ == CameraModelId::kSimplePinhole || model_ == CameraModelId::kPinhole;
}

Eigen::Matrix3d Camera::K() const {
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();
  K(0, 0) = fx();
  K(1, 1) = fy();
  K(0, 2) = cx();
  K(1, 2) = cy();
  return K;
}

void Camera::CheckPinholeFamily(const char* what) const {
  MVS2_CHECK(IsPinholeFamily(), what << " needs an undistorted (SIMPLE_PINHOLE or PINHOLE) camera, got "
                                     << model_info().name << "; run colmap image_undistorter first");
}

Eigen::Vector2d Camera::project(const Eigen::Vector3d& point_cam) const {
  CheckPinholeFamily("projection");
  return {fx() * point_cam.x() / point_cam.z() + cx(), fy() * point_cam.y() / point_cam.z() + cy()};
}

Eigen::Vector3d Camera::ray(const Eigen::Vector2d& pixel) const {
  CheckPinholeFamily("unprojection");
  return {(pixel.x() - cx()) / fx(), (pixel.y() - cy()) / fy(), 1.0};
}

Eigen::Vector3d Camera::unproject(const Eigen::Vector2d& pixel, double depth) const { return ray(pixel) * depth; }

bool Camera::InImage(const Eigen::Vector2d& pixel) const {
  return pixel.x() >= 0 && pixel.y() >= 0 && pixel.x() < width_ && pixel.y() < height_;
}

Camera Camera::scaled(int new_width, int new_height) const {
  MVS2_CHECK(new_width > 0 && new_height > 0,
             "cannot scale camera " << ToString() << " to " << new_width << "x" << new_height);
  const double sx = static_cast<double>(new_width) / width_;
  const double sy = static_cast<double>(new_height) / height_;
  std::vector<double> params = params_;
  const CameraModelInfo& info = model_info();
  if (info.focal_indices.size() == 1) {
    // A single focal length cannot follow different x and y factors; COLMAP uses their mean too.
    params[info.focal_indices[0]] *= 0.5 * (sx + sy);
  } else {
    params[info.focal_indices[0]] *= sx;
    params[info.focal_indices[1]] *= sy;
  }
  params[info.principal_indices[0]] *= sx;
  params[info.principal_indices[1]] *= sy;
  return Camera(model_, new_width, new_height, std::move(params));
}

Camera Camera::scaled_to_max_size(int max_size) const {
  MVS2_CHECK_GT(max_size, 0, "maximum image size must be positive");
  const int longest = std::max(width_, height_);
  if (longest <= max_size) return *this;
  const double scale = static_cast<double>(max_size) / longest;
  const int new_width = std::max(1, static_cast<int>(std::lround(scale * width_)));
  const int new_height = std::max(1, static_cast<int>(std::lround(scale * height_)));
  return scaled(new_width, new_height);
}

bool Camera::operator==(const Camera& other) const {
  return model_ == other.model_ && width_ == other.width_ && height_ == other.height_ && params_ == other.params_;
}

std::string Camera::ToString() const {
  std::ostringstream out;
  out << model_info().name << " " << width_ << "x" << height_ << " [";
  for (size_t i = 0; i < params_.size(); ++i) out << (i ? ", " : "") << params_[i];
  out << "]";
  return out.str();
}

}  // namespace mvs2
