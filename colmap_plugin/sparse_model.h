// COLMAP sparse models (cameras, images, points3D), binary and text, as in specs/colmap_formats.md.
// The Debian colmap 3.8 binary is the judge: what it writes we read, and what we write it reads.
#pragma once

#include <cstdint>
#include <limits>
#include <map>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/camera.h"
#include "core/pose.h"
#include "core/view.h"

namespace mvs2 {
namespace colmap {

constexpr uint64_t kInvalidPoint3DId = std::numeric_limits<uint64_t>::max();

struct Point2D {
  Eigen::Vector2d xy = Eigen::Vector2d::Zero();  // pixel coordinates, corner convention
  uint64_t point3D_id = kInvalidPoint3DId;
  bool HasPoint3D() const { return point3D_id != kInvalidPoint3DId; }
};

struct Image {
  uint32_t image_id = 0;
  std::string name;
  uint32_t camera_id = 0;
  Pose pose;  // world to camera
  std::vector<Point2D> points2D;
};

struct TrackElement {
  uint32_t image_id = 0;
  uint32_t point2D_idx = 0;
};

struct Point3D {
  uint64_t point3D_id = 0;
  Eigen::Vector3d xyz = Eigen::Vector3d::Zero();
  Eigen::Matrix<uint8_t, 3, 1> rgb = Eigen::Matrix<uint8_t, 3, 1>::Zero();
  double error = 0.0;
  std::vector<TrackElement> track;
};

struct Reconstruction {
  std::map<uint32_t, Camera> cameras;  // by camera_id
  std::vector<Image> images;           // in file order: .vis indices and view indices refer to this order
  std::vector<Point3D> points3D;       // in file order
  // False for a model read without its images' 2D points (SparseModelReadOptions): every Image::points2D is
  // empty, num_points2D[i] is how many the file holds for image i (the tracks index them), and the
  // observations are the tracks. Such a model cannot be written.
  bool has_points2D = true;
  std::vector<uint64_t> num_points2D;

  // Index into `images` of the image with this id or name, or -1.
  int FindImage(uint32_t image_id) const;
  int FindImageByName(const std::string& name) const;
  // Cross-references: every image's camera exists, every track element names an existing image and 2D point
  // whose point3D_id is this point, and every 2D point's point3D_id exists (without 2D points: the track's 2D
  // point index is within the image's count). Throws naming `source`, the record and the value.
  void Check(const std::string& source) const;
};

enum class ModelFormat { kBinary, kText };

struct SparseModelReadOptions {
  // False: the images' 2D points are skipped, not kept (Reconstruction::has_points2D). They are most of a
  // model (24 bytes each in images.bin and in memory); the depth stage needs the poses and the tracks only.
  bool points2D = true;
};

// Reads a model folder. `path` may be the folder with the files itself, or a parent holding `0/` (as
// `sparse/` does after the mapper). Binary files are preferred when all three exist, else text.
Reconstruction ReadSparseModel(const std::string& path, const SparseModelReadOptions& options = {});
// Writes cameras, images and points3D in the format (atomic per file); creates the folder.
void WriteSparseModel(const Reconstruction& model, const std::string& path, ModelFormat format);
// The journal of WriteSparseModel's commit of the three files: DIR/.mvs2-model.commit.
std::string ModelJournalPath(const std::string& dir);

// The folder that ReadSparseModel would read for `path` (itself, or `path/0`); throws when neither has a model.
std::string ResolveSparseModelPath(const std::string& path);

// Views (name, camera, pose) in image file order; depth ranges and neighbours are left unset.
ViewSet ToViewSet(const Reconstruction& model);

}  // namespace colmap
}  // namespace mvs2
