// The dense workspace we write is consumed by the real colmap binary: stereo_fusion fuses our exact depth and
// normal maps of an analytic scene onto the true surface, and poisson_mesher meshes the fused.ply we write.
#include <cmath>
#include <cstring>
#include <filesystem>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "colmap_plugin/dense_io.h"
#include "core/depth_geometry.h"
#include "colmap_plugin/sparse_model.h"
#include "colmap_plugin/view_selection.h"
#include "core/file_io.h"
#include "tests/test_util.h"

namespace fs = std::filesystem;

namespace mvs2 {
namespace colmap {
namespace {

// A textured plane z = 0 seen by `kNumViews` exact pinhole cameras about 1.5 units in front of it (z < 0),
// with its depth and normal maps computed by ray-plane intersection.
class PlaneScene {
 public:
  static constexpr int kNumViews = 6;
  static constexpr int kWidth = 96;
  static constexpr int kHeight = 72;

  PlaneScene() {
    model_.cameras.emplace(1, Camera::Pinhole(kWidth, kHeight, 90, 92, kWidth / 2.0 + 0.3, kHeight / 2.0 - 0.2));
    for (int i = 0; i < kNumViews; ++i) {
      const double angle = 2 * M_PI * i / kNumViews;
      const Eigen::Vector3d eye(0.35 * std::cos(angle), 0.35 * std::sin(angle), -1.5);
      const Eigen::Vector3d target(0.02 * i, -0.01 * i, 0.0);
      Image image;
      image.image_id = static_cast<uint32_t>(i + 1);
      image.name = "plane_" + std::to_string(i) + ".png";
      image.camera_id = 1;
      image.pose = Pose::LookAt(eye, target, Eigen::Vector3d(0, -1, 0));
      model_.images.push_back(image);
    }
    // Exact sparse points on the plane seen by every view, so that stereo_fusion finds the overlaps.
    uint64_t id = 1;
    for (double x = -0.3; x <= 0.3001; x += 0.1) {
      for (double y = -0.2; y <= 0.2001; y += 0.1) {
        Point3D point;
        point.point3D_id = id++;
        point.xyz = Eigen::Vector3d(x, y, 0);
        for (Image& image : model_.images) {
          const Eigen::Vector2d uv = camera().project(image.pose.apply(point.xyz));
          if (!camera().InImage(uv)) continue;
          point.track.push_back({image.image_id, static_cast<uint32_t>(image.points2D.size())});
          image.points2D.push_back({uv, point.point3D_id});
        }
        if (point.track.size() < 2) {
          for (const TrackElement& e : point.track) model_.images[e.image_id - 1].points2D[e.point2D_idx].point3D_id = kInvalidPoint3DId;
          continue;
        }
        model_.points3D.push_back(point);
      }
    }
  }

  const Camera& camera() const { return model_.cameras.at(1); }
  const Reconstruction& model() const { return model_; }

  static Eigen::Matrix<uint8_t, 3, 1> Texture(const Eigen::Vector3d& x) {
    // Fine checkerboard plus smooth colour gradients: unambiguous for fusion's colour averaging.
    const int checker = (static_cast<int>(std::floor(x.x() * 25)) + static_cast<int>(std::floor(x.y() * 25))) & 1;
    return Eigen::Matrix<uint8_t, 3, 1>(static_cast<uint8_t>(40 + 170 * checker),
                                        static_cast<uint8_t>(std::clamp(128 + 300 * x.x(), 0.0, 255.0)),
                                        static_cast<uint8_t>(std::clamp(128 + 300 * x.y(), 0.0, 255.0)));
  }

  // Writes images/, sparse/, stereo/{depth_maps,normal_maps,patch-match.cfg,fusion.cfg}.
  // `pixel_offset`: the image point of map pixel (row, col) is (col + offset, row + offset).
  void WriteWorkspace(const std::string& workspace, double pixel_offset) const {
    CreateDirectories(workspace + "/images");
    CreateDirectories(workspace + "/stereo/depth_maps");
    CreateDirectories(workspace + "/stereo/normal_maps");
    WriteSparseModel(model_, workspace + "/sparse", ModelFormat::kBinary);
    std::vector<std::string> names;
    for (const Image& image : model_.images) {
      DepthMap depth(kWidth, kHeight);
      NormalMap normal(kWidth, kHeight);
      RgbImage rgb(kWidth, kHeight);
      const Eigen::Matrix3d R = image.pose.R();
      const Eigen::Vector3d center = image.pose.center();
      // The plane's normal, facing the cameras, in this camera's frame.
      const Eigen::Vector3f n_cam = (R * Eigen::Vector3d(0, 0, -1)).cast<float>();
      for (int r = 0; r < kHeight; ++r) {
        for (int c = 0; c < kWidth; ++c) {
          const Eigen::Vector3d ray_cam = camera().ray(Eigen::Vector2d(c + pixel_offset, r + pixel_offset));  // z = 1
          const Eigen::Vector3d ray_world = R.transpose() * ray_cam;
          const double s = -center.z() / ray_world.z();  // ray-plane intersection; z-depth is s
          const Eigen::Vector3d x = center + s * ray_world;
          depth.at(r, c) = static_cast<float>(s);
          normal.set_normal(r, c, n_cam);
          const Eigen::Matrix<uint8_t, 3, 1> color = Texture(x);
          for (int k = 0; k < 3; ++k) rgb.at(r, c, k) = color[k];
        }
      }
      WriteImage(workspace + "/images/" + image.name, rgb);
      WriteDepthMap(MapPath(workspace, image.name, MapKind::kDepth), depth);
      WriteNormalMap(MapPath(workspace, image.name, MapKind::kNormal), normal);
      names.push_back(image.name);
    }
    ViewSelectionOptions options;
    options.min_score = 0.0;
    WritePatchMatchConfig(workspace + "/stereo/patch-match.cfg", ToPatchMatchEntries(model_, SelectViews(model_, options)));
    WriteFusionConfig(workspace + "/stereo/fusion.cfg", names);
  }

 private:
  Reconstruction model_;
};

// Runs colmap stereo_fusion on the workspace; returns its output.
std::string RunStereoFusion(const std::string& ws) {
  const test::CommandResult fusion = test::RunCommand(
      "QT_QPA_PLATFORM=offscreen colmap stereo_fusion --workspace_path " + ws +
      " --workspace_format COLMAP --input_type geometric --output_path " + ws + "/fused.ply");
  EXPECT_EQ(fusion.exit_code, 0) << fusion.output;
  return fusion.output;
}

double MaxAbsZ(const std::vector<FusedPoint>& points) {
  double max_z = 0.0;
  for (const FusedPoint& p : points) max_z = std::max(max_z, static_cast<double>(std::abs(p.xyz.z())));
  return max_z;
}

// COLMAP's dense stage reads map pixel (row, col) as the image point (col, row): maps written with pixel
// centres at +0.5 (the sparse model's convention) fuse half a pixel off the surface.
TEST(DenseColmapTest, StereoFusionReadsMapPixelsAtIntegerImagePoints) {
  const PlaneScene scene;
  test::TempDir dir;
  scene.WriteWorkspace(dir / "integer", kMapPixelOffset);
  scene.WriteWorkspace(dir / "half", 0.5);
  RunStereoFusion(dir / "integer");
  RunStereoFusion(dir / "half");
  EXPECT_LT(MaxAbsZ(ReadFusedPly(dir / "integer/fused.ply")), 1e-4);
  EXPECT_GT(MaxAbsZ(ReadFusedPly(dir / "half/fused.ply")), 1e-3);
}

TEST(DenseColmapTest, StereoFusionFusesOurMapsOntoTheTrueSurface) {
  const PlaneScene scene;
  test::TempDir dir;
  const std::string ws = dir / "dense";
  scene.WriteWorkspace(ws, kMapPixelOffset);
  const std::string output = RunStereoFusion(ws);
  const std::vector<FusedPoint> points = ReadFusedPly(ws + "/fused.ply");
  // Every pixel of every view is on the plane and consistent: most pixels end up in some fused point.
  // (stereo_fusion merges a dozen or more pixels into each point.)
  ASSERT_GT(points.size(), static_cast<size_t>(PlaneScene::kWidth * PlaneScene::kHeight / 8)) << output;
  Eigen::Vector3f lo = points[0].xyz, hi = points[0].xyz;
  for (const FusedPoint& p : points) lo = lo.cwiseMin(p.xyz), hi = hi.cwiseMax(p.xyz);
  // Each view sees about 1.6 x 1.2 units of the plane; the fused cloud covers their common part.
  EXPECT_GT(hi.x() - lo.x(), 1.0);
  EXPECT_GT(hi.y() - lo.y(), 0.7);
  double max_z = 0.0, max_normal_angle = 0.0;
  for (const FusedPoint& p : points) {
    max_z = std::max(max_z, static_cast<double>(std::abs(p.xyz.z())));
    max_normal_angle = std::max(max_normal_angle, std::acos(std::clamp(-p.normal.z() / p.normal.norm(), -1.0f, 1.0f)) *
                                                      180.0 / M_PI);
    ASSERT_GE(p.visibility.size(), 2u);
    for (uint32_t index : p.visibility) ASSERT_LT(index, static_cast<uint32_t>(PlaneScene::kNumViews));
  }
  // float32 depths at 1.5 units: the fused points sit on z = 0 to float precision.
  EXPECT_LT(max_z, 1e-4);
  EXPECT_LT(max_normal_angle, 0.5);
  // Colours come from our images: a fused point's colour is the texture at its position (averaged over views,
  // so allow for points near a checker edge).
  int colour_matches = 0;
  for (const FusedPoint& p : points) {
    const auto expected = PlaneScene::Texture(p.xyz.cast<double>());
    if (std::abs(int(expected[1]) - int(p.rgb[1])) <= 3 && std::abs(int(expected[2]) - int(p.rgb[2])) <= 3) ++colour_matches;
  }
  EXPECT_GT(colour_matches, static_cast<int>(0.9 * points.size()));
  // Our writer produces colmap's header byte for byte.
  const std::string theirs = ReadFile(ws + "/fused.ply");
  WriteFusedPly(dir / "ours.ply", points);
  const std::string ours = ReadFile(dir / "ours.ply");
  EXPECT_EQ(ours, theirs);
  EXPECT_EQ(ReadFile(dir / "ours.ply.vis"), ReadFile(ws + "/fused.ply.vis"));
}

TEST(DenseColmapTest, PoissonMesherAcceptsOurFusedPly) {
  // Points sampled on a sphere with outward normals, written by our writer.
  std::vector<FusedPoint> points;
  for (int i = 0; i < 3000; ++i) {
    const double z = test::Uniform(-1, 1), phi = test::Uniform(0, 2 * M_PI);
    const Eigen::Vector3d n(std::sqrt(1 - z * z) * std::cos(phi), std::sqrt(1 - z * z) * std::sin(phi), z);
    FusedPoint p;
    p.xyz = (0.5 * n).cast<float>();
    p.normal = n.cast<float>();
    p.rgb = Eigen::Matrix<uint8_t, 3, 1>(200, 100, 50);
    p.visibility = {0, 1};
    points.push_back(p);
  }
  test::TempDir dir;
  WriteFusedPly(dir / "fused.ply", points);
  const test::CommandResult mesher = test::RunCommand("QT_QPA_PLATFORM=offscreen colmap poisson_mesher --input_path " +
                                                      (dir / "fused.ply") + " --output_path " + (dir / "mesh.ply") +
                                                      // One thread: its OpenMP solver spins 40x slower on 2 busy cores.
                                                      " --PoissonMeshing.depth 6 --PoissonMeshing.trim 0"
                                                      " --PoissonMeshing.num_threads 1");
  ASSERT_EQ(mesher.exit_code, 0) << mesher.output;
  // The mesh (float x y z, uchar r g b per vertex) lies on the sphere our points sample.
  const std::string mesh = ReadFile(dir / "mesh.ply");
  const size_t at = mesh.find("element vertex ");
  ASSERT_NE(at, std::string::npos);
  const long vertices = std::stol(mesh.substr(at + 15));
  ASSERT_GT(vertices, 100);
  EXPECT_NE(mesh.find("element face "), std::string::npos);
  const size_t body = mesh.find("end_header\n") + 11;
  ASSERT_NE(mesh.find("property uchar blue\nelement face"), std::string::npos) << mesh.substr(0, body);
  double mean_error = 0.0;
  for (long i = 0; i < vertices; ++i) {
    float xyz[3];
    std::memcpy(xyz, mesh.data() + body + 15 * i, sizeof(xyz));
    mean_error += std::abs(Eigen::Vector3f(xyz[0], xyz[1], xyz[2]).norm() - 0.5) / vertices;
  }
  EXPECT_LT(mean_error, 0.01);
}

}  // namespace
}  // namespace colmap
}  // namespace mvs2
