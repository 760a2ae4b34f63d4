// Small helpers of bench/run_pipeline_bench.sh for the Middlebury scenes (not part of the product):
//   scene_tools middlebury_model PAR_TXT WIDTH HEIGHT OUT_DIR
//       the exact cameras of a Middlebury *_par.txt ("name k11..k33 r11..r33 t1 t2 t3", P = K [R | t]) as a COLMAP
//       TXT model (PINHOLE cameras, no points), for `mvs2-pipeline --align_to OUT_DIR`;
//   scene_tools bbox_fraction FUSED_PLY x0 y0 z0 x1 y1 z1
//       prints "points N inside M fraction F" for the points of a fused.ply inside the box.
// and of bench/run_matcher_bench.sh for rendered scenes:
//   scene_tools gps_images SPARSE IMAGES OUT_DIR METRES_PER_UNIT
//       the images of a model as JPEG files OUT_DIR/STEM.jpg whose EXIF carries the GPS position of their exact
//       camera centre (x east, y north, z up, METRES_PER_UNIT metres per scene unit, around 47.3769 N 8.5417 E);
//   scene_tools camera_error EXACT_SPARSE MODEL
//       prints "cameras N diameter D mean E max M" for the camera centres of MODEL against EXACT_SPARSE after a
//       similarity alignment (colmap_plugin/alignment.h), in scene units.
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <sstream>
#include <string>

#include <Eigen/Geometry>
#include <Eigen/SVD>

#include <filesystem>

#include "colmap_plugin/alignment.h"
#include "colmap_plugin/dense_io.h"
#include "colmap_plugin/exif_gps.h"
#include "core/file_io.h"
#include "colmap_plugin/sparse_model.h"
#include "core/error.h"

namespace {

double ParseNumber(const std::string& text, const char* what) {
  char* end = nullptr;
  const double value = std::strtod(text.c_str(), &end);
  MVS2_CHECK(end != text.c_str() && *end == '\0', "scene_tools: " << what << " '" << text << "' is not a number");
  return value;
}

int MiddleburyModel(const std::string& par_path, int width, int height, const std::string& out_dir) {
  std::ifstream in(par_path);
  MVS2_CHECK(in.is_open(), par_path << ": cannot open");
  int count = 0;
  in >> count;
  MVS2_CHECK(in && count > 0, par_path << ": expected the number of images on the first line");
  mvs2::colmap::Reconstruction model;
  for (int i = 0; i < count; ++i) {
    std::string name;
    double v[21];
    in >> name;
    for (double& x : v) in >> x;
    MVS2_CHECK(in, par_path << ": line " << i + 2 << " does not have a name and 21 numbers");
    Eigen::Matrix3d K, R;
    K << v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7], v[8];
    R << v[9], v[10], v[11], v[12], v[13], v[14], v[15], v[16], v[17];
    const Eigen::Vector3d t(v[18], v[19], v[20]);
    const uint32_t id = static_cast<uint32_t>(i + 1);
    model.cameras[id] = mvs2::Camera::FromK(width, height, K);
    mvs2::colmap::Image image;
    image.image_id = id;
    image.camera_id = id;
    image.name = name;
    // The published rotations are orthonormal to about 1e-5 only: the nearest rotation (SVD).
    const Eigen::JacobiSVD<Eigen::Matrix3d> svd(R, Eigen::ComputeFullU | Eigen::ComputeFullV);
    image.pose = mvs2::Pose::FromRotation(svd.matrixU() * svd.matrixV().transpose(), t);
    model.images.push_back(image);
  }
  mvs2::colmap::WriteSparseModel(model, out_dir, mvs2::colmap::ModelFormat::kText);
  std::cout << "scene_tools: " << count << " exact cameras of " << par_path << " -> " << out_dir << std::endl;
  return 0;
}

int BboxFraction(const std::string& ply, const Eigen::AlignedBox3d& box) {
  const std::vector<mvs2::FusedPoint> points = mvs2::colmap::ReadFusedPly(ply);
  size_t inside = 0;
  for (const mvs2::FusedPoint& p : points) inside += box.contains(p.xyz.cast<double>()) ? 1 : 0;
  std::cout << "points " << points.size() << " inside " << inside << " fraction "
            << (points.empty() ? 0.0 : static_cast<double>(inside) / points.size()) << std::endl;
  return 0;
}

int GpsImages(const std::string& sparse, const std::string& images, const std::string& out_dir, double scale) {
  const mvs2::colmap::Reconstruction model = mvs2::colmap::ReadSparseModel(sparse);
  const mvs2::colmap::GpsPosition origin{47.3769, 8.5417, 400.0};
  mvs2::CreateDirectories(out_dir);
  for (const mvs2::colmap::Image& image : model.images) {
    const std::string jpeg = out_dir + "/" + std::filesystem::path(image.name).stem().string() + ".jpg";
    mvs2::colmap::WriteImage(jpeg, mvs2::colmap::ReadImage(images + "/" + image.name));
    const mvs2::colmap::GpsPosition gps = mvs2::colmap::GpsFromLocal(origin, scale * image.pose.center());
    mvs2::WriteTextFileAtomic(jpeg, mvs2::colmap::AddExifGps(mvs2::ReadFile(jpeg), gps));
  }
  std::cout << "scene_tools: " << model.images.size() << " JPEG images with GPS in " << out_dir << std::endl;
  return 0;
}

int CameraError(const std::string& exact_path, const std::string& model_path) {
  const mvs2::colmap::Reconstruction exact = mvs2::colmap::ReadSparseModel(exact_path);
  const mvs2::colmap::Reconstruction model = mvs2::colmap::ReadSparseModel(model_path);
  std::vector<Eigen::Vector3d> source, target;
  for (const mvs2::colmap::Image& image : model.images) {
    // The GPS copies are STEM.jpg of the exact model's STEM.png.
    const std::string stem = std::filesystem::path(image.name).stem().string();
    for (const mvs2::colmap::Image& e : exact.images) {
      if (std::filesystem::path(e.name).stem().string() != stem) continue;
      source.push_back(image.pose.center());
      target.push_back(e.pose.center());
    }
  }
  MVS2_CHECK(source.size() >= 3, model_path << ": only " << source.size() << " cameras are in " << exact_path);
  double diameter = 0;
  for (const Eigen::Vector3d& a : target)
    for (const Eigen::Vector3d& b : target) diameter = std::max(diameter, (a - b).norm());
  const mvs2::colmap::AlignmentResult alignment = mvs2::colmap::AlignSimilarity(source, target);
  double mean = 0, worst = 0;
  for (double e : alignment.residuals) {
    mean += e / alignment.residuals.size();
    worst = std::max(worst, e);
  }
  std::cout << "cameras " << source.size() << " diameter " << diameter << " mean " << mean << " max " << worst
            << std::endl;
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    const std::string command = argc > 1 ? argv[1] : "";
    if (command == "middlebury_model" && argc == 6) {
      return MiddleburyModel(argv[2], static_cast<int>(ParseNumber(argv[3], "width")),
                             static_cast<int>(ParseNumber(argv[4], "height")), argv[5]);
    }
    if (command == "bbox_fraction" && argc == 9) {
      Eigen::AlignedBox3d box;
      box.min() << ParseNumber(argv[3], "x0"), ParseNumber(argv[4], "y0"), ParseNumber(argv[5], "z0");
      box.max() << ParseNumber(argv[6], "x1"), ParseNumber(argv[7], "y1"), ParseNumber(argv[8], "z1");
      return BboxFraction(argv[2], box);
    }
    if (command == "gps_images" && argc == 6) {
      return GpsImages(argv[2], argv[3], argv[4], ParseNumber(argv[5], "metres per unit"));
    }
    if (command == "camera_error" && argc == 4) return CameraError(argv[2], argv[3]);
    std::cerr << "usage: scene_tools middlebury_model PAR_TXT WIDTH HEIGHT OUT_DIR\n"
                 "       scene_tools bbox_fraction FUSED_PLY x0 y0 z0 x1 y1 z1\n"
                 "       scene_tools gps_images SPARSE IMAGES OUT_DIR METRES_PER_UNIT\n"
                 "       scene_tools camera_error EXACT_SPARSE MODEL\n";
    return 2;
  } catch (const std::exception& e) {
    std::cerr << e.what() << std::endl;
    return 1;
  }
}
