#include "colmap_plugin/testing.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <numeric>

#include <gtest/gtest.h>

#include "tests/test_util.h"

namespace mvs2 {
namespace colmap {
namespace testing {

namespace {

std::vector<double> RandomParams(const CameraModelInfo& info, int width, int height) {
  std::vector<double> params;
  for (size_t p = 0; p < info.param_names.size(); ++p) {
    const std::string name = info.param_names[p];
    if (name == "f" || name == "fx" || name == "fy") {
      params.push_back(test::Uniform(400.0, 900.0));
    } else if (name == "cx") {
      params.push_back(width / 2.0 + test::Uniform(-5.0, 5.0));
    } else if (name == "cy") {
      params.push_back(height / 2.0 + test::Uniform(-5.0, 5.0));
    } else if (name == "omega") {
      params.push_back(test::Uniform(0.5, 1.0));
    } else {
      params.push_back(test::Uniform(-0.05, 0.05));  // distortion: small, with either sign
    }
  }
  return params;
}

Pose RandomPose() {
  Eigen::Vector4d q(test::Uniform(-1, 1), test::Uniform(-1, 1), test::Uniform(-1, 1), test::Uniform(-1, 1));
  if (q.norm() < 0.1) q = Eigen::Vector4d(1, 0, 0, 0);
  return Pose(q, Eigen::Vector3d(test::Uniform(-3, 3), test::Uniform(-3, 3), test::Uniform(-3, 3)));
}

bool Near(double expected, double actual, double rel_tol) {
  return std::abs(expected - actual) <= rel_tol * std::max(1.0, std::abs(expected));
}

}  // namespace

Reconstruction MakeRandomModel(int num_images, int num_points) {
  Reconstruction model;
  for (const CameraModelInfo& info : CameraModels()) {
    const int width = 200 + static_cast<int>(test::Uniform(0, 1000));
    const int height = 150 + static_cast<int>(test::Uniform(0, 800));
    const uint32_t camera_id = 10 + 3 * static_cast<uint32_t>(info.id);
    model.cameras.emplace(camera_id, Camera(info.id, width, height, RandomParams(info, width, height)));
  }
  std::vector<uint32_t> camera_ids;
  for (const auto& entry : model.cameras) camera_ids.push_back(entry.first);
  for (int i = 0; i < num_images; ++i) {
    Image image;
    image.image_id = 5 + 7 * static_cast<uint32_t>(i);
    image.name = (i % 3 == 0 ? "sub/dir/" : "") + std::string("image_") + std::to_string(i) + ".png";
    image.camera_id = camera_ids[i % camera_ids.size()];
    image.pose = RandomPose();
    model.images.push_back(image);
  }
  // Unobserved 2D points on every image but the last, which stays without any 2D point.
  for (int i = 0; i + 1 < num_images; ++i) {
    const Camera& camera = model.cameras.at(model.images[i].camera_id);
    const int extra = 1 + static_cast<int>(test::Uniform(0, 5));
    for (int k = 0; k < extra; ++k) {
      Point2D point;
      point.xy = Eigen::Vector2d(test::Uniform(0, camera.width()), test::Uniform(0, camera.height()));
      model.images[i].points2D.push_back(point);
    }
  }
  for (int p = 0; p < num_points; ++p) {
    Point3D point;
    point.point3D_id = 1000 + 13 * static_cast<uint64_t>(p);
    point.xyz = Eigen::Vector3d(test::Uniform(-10, 10), test::Uniform(-10, 10), test::Uniform(-10, 10));
    point.rgb = Eigen::Matrix<uint8_t, 3, 1>(static_cast<uint8_t>(test::Uniform(0, 256)),
                                             static_cast<uint8_t>(test::Uniform(0, 256)),
                                             static_cast<uint8_t>(test::Uniform(0, 256)));
    point.error = test::Uniform(0.0, 2.0);
    const int track_length = 2 + static_cast<int>(test::Uniform(0, 3));
    std::vector<int> candidates(std::max(1, num_images - 1));
    std::iota(candidates.begin(), candidates.end(), 0);
    std::shuffle(candidates.begin(), candidates.end(), test::Rng());
    for (int k = 0; k < std::min<int>(track_length, static_cast<int>(candidates.size())); ++k) {
      Image& image = model.images[candidates[k]];
      const Camera& camera = model.cameras.at(image.camera_id);
      Point2D observation;
      observation.xy = Eigen::Vector2d(test::Uniform(0, camera.width()), test::Uniform(0, camera.height()));
      observation.point3D_id = point.point3D_id;
      point.track.push_back({image.image_id, static_cast<uint32_t>(image.points2D.size())});
      image.points2D.push_back(observation);
    }
    model.points3D.push_back(point);
  }
  model.Check("MakeRandomModel");
  return model;
}

Reconstruction MakeRingScene(const RingSceneOptions& options) {
  Reconstruction model;
  const Camera camera = Camera::Pinhole(options.width, options.height, options.focal, options.focal,
                                        options.width / 2.0, options.height / 2.0);
  model.cameras.emplace(1, camera);
  for (int i = 0; i < options.num_images; ++i) {
    const double angle = 2.0 * M_PI * i / options.num_images;
    const Eigen::Vector3d eye(options.radius * std::cos(angle), options.radius * std::sin(angle),
                              options.height_above);
    Image image;
    image.image_id = static_cast<uint32_t>(i + 1);
    char name[32];
    std::snprintf(name, sizeof(name), "view_%03d.png", i);
    image.name = name;
    image.camera_id = 1;
    image.pose = Pose::LookAt(eye, Eigen::Vector3d::Zero(), Eigen::Vector3d(0, 0, 1));
    model.images.push_back(image);
  }
  for (int p = 0; p < options.num_points; ++p) {
    Eigen::Vector3d x;
    do {
      x = Eigen::Vector3d(test::Uniform(-1, 1), test::Uniform(-1, 1), test::Uniform(-1, 1));
    } while (x.norm() > 1.0);
    Point3D point;
    point.point3D_id = static_cast<uint64_t>(p + 1);
    point.xyz = options.point_radius * x;
    point.rgb = Eigen::Matrix<uint8_t, 3, 1>(128, 128, 128);
    for (Image& image : model.images) {
      const Eigen::Vector3d xc = image.pose.apply(point.xyz);
      if (xc.z() <= 0) continue;
      const Eigen::Vector2d uv = camera.project(xc);
      if (!camera.InImage(uv)) continue;
      Point2D observation;
      observation.xy = uv;
      observation.point3D_id = point.point3D_id;
      point.track.push_back({image.image_id, static_cast<uint32_t>(image.points2D.size())});
      image.points2D.push_back(observation);
    }
    if (point.track.size() >= 2) {
      model.points3D.push_back(point);
    } else {
      // Too few views: undo the observations so every 2D point with a 3D id stays valid.
      for (const TrackElement& element : point.track) {
        model.images[element.image_id - 1].points2D[element.point2D_idx].point3D_id = kInvalidPoint3DId;
      }
    }
  }
  model.Check("MakeRingScene");
  return model;
}

void ExpectModelsNear(const Reconstruction& expected, const Reconstruction& actual, double rel_tol,
                      const std::string& context) {
  SCOPED_TRACE(context);
  ASSERT_EQ(expected.cameras.size(), actual.cameras.size());
  for (const auto& [camera_id, camera] : expected.cameras) {
    const auto it = actual.cameras.find(camera_id);
    ASSERT_NE(it, actual.cameras.end()) << "camera " << camera_id;
    EXPECT_EQ(camera.model(), it->second.model()) << "camera " << camera_id;
    EXPECT_EQ(camera.width(), it->second.width()) << "camera " << camera_id;
    EXPECT_EQ(camera.height(), it->second.height()) << "camera " << camera_id;
    ASSERT_EQ(camera.params().size(), it->second.params().size()) << "camera " << camera_id;
    for (size_t p = 0; p < camera.params().size(); ++p) {
      EXPECT_TRUE(Near(camera.params()[p], it->second.params()[p], rel_tol))
          << "camera " << camera_id << " param " << p << ": " << camera.params()[p] << " vs "
          << it->second.params()[p];
    }
  }
  ASSERT_EQ(expected.images.size(), actual.images.size());
  for (const Image& image : expected.images) {
    const int index = actual.FindImage(image.image_id);
    ASSERT_GE(index, 0) << "image " << image.image_id;
    const Image& other = actual.images[index];
    EXPECT_EQ(image.name, other.name);
    EXPECT_EQ(image.camera_id, other.camera_id) << image.name;
    for (int k = 0; k < 4; ++k) {
      EXPECT_TRUE(Near(image.pose.q[k], other.pose.q[k], rel_tol)) << image.name << " q" << k;
    }
    for (int k = 0; k < 3; ++k) {
      EXPECT_TRUE(Near(image.pose.t[k], other.pose.t[k], rel_tol)) << image.name << " t" << k;
    }
    ASSERT_EQ(image.points2D.size(), other.points2D.size()) << image.name;
    for (size_t k = 0; k < image.points2D.size(); ++k) {
      EXPECT_TRUE(Near(image.points2D[k].xy.x(), other.points2D[k].xy.x(), rel_tol)) << image.name << " " << k;
      EXPECT_TRUE(Near(image.points2D[k].xy.y(), other.points2D[k].xy.y(), rel_tol)) << image.name << " " << k;
      EXPECT_EQ(image.points2D[k].point3D_id, other.points2D[k].point3D_id) << image.name << " " << k;
    }
  }
  ASSERT_EQ(expected.points3D.size(), actual.points3D.size());
  std::map<uint64_t, const Point3D*> by_id;
  for (const Point3D& point : actual.points3D) by_id[point.point3D_id] = &point;
  for (const Point3D& point : expected.points3D) {
    const auto it = by_id.find(point.point3D_id);
    ASSERT_NE(it, by_id.end()) << "point3D " << point.point3D_id;
    const Point3D& other = *it->second;
    for (int k = 0; k < 3; ++k) {
      EXPECT_TRUE(Near(point.xyz[k], other.xyz[k], rel_tol)) << "point3D " << point.point3D_id;
      EXPECT_EQ(point.rgb[k], other.rgb[k]) << "point3D " << point.point3D_id;
    }
    EXPECT_TRUE(Near(point.error, other.error, rel_tol)) << "point3D " << point.point3D_id;
    ASSERT_EQ(point.track.size(), other.track.size()) << "point3D " << point.point3D_id;
    // COLMAP keeps track order; compare as sets anyway so a reordering writer is not flagged.
    auto key = [](const TrackElement& e) { return (static_cast<uint64_t>(e.image_id) << 32) | e.point2D_idx; };
    std::vector<uint64_t> a, b;
    for (const TrackElement& e : point.track) a.push_back(key(e));
    for (const TrackElement& e : other.track) b.push_back(key(e));
    std::sort(a.begin(), a.end());
    std::sort(b.begin(), b.end());
    EXPECT_EQ(a, b) << "point3D " << point.point3D_id;
  }
}

// An 8-bit grey TIFF of one strip, little-endian, written by hand: `strip` bytes follow the IFD.
std::string HandWrittenTiff(uint32_t width, uint32_t height, uint16_t compression, const std::string& strip) {
  struct Entry {
    uint16_t tag, type;
    uint32_t value;
  };
  const uint32_t strip_offset = 8 + 2 + 9 * 12 + 4;
  const std::vector<Entry> entries = {{256, 4, width},       {257, 4, height},       {258, 3, 8},
                                      {259, 3, compression}, {262, 3, 1},            {273, 4, strip_offset},
                                      {277, 3, 1},           {278, 4, height},       {279, 4, uint32_t(strip.size())}};
  std::string out("II*\0", 4);
  auto le = [&](uint32_t v, int bytes) {
    for (int k = 0; k < bytes; ++k) out += static_cast<char>(v >> (8 * k));
  };
  le(8, 4);
  le(static_cast<uint32_t>(entries.size()), 2);
  for (const Entry& e : entries) {
    le(e.tag, 2);
    le(e.type, 2);
    le(1, 4);
    le(e.value, e.type == 3 ? 2 : 4);
    if (e.type == 3) le(0, 2);
  }
  le(0, 4);
  return out + strip;
}

}  // namespace testing
}  // namespace colmap
}  // namespace mvs2
