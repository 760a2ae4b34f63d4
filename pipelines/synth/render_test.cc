#include "pipelines/synth/render.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <gtest/gtest.h>

#include "colmap_plugin/dense_io.h"
#include "colmap_plugin/sparse_model.h"
#include "core/depth_geometry.h"
#include "core/error.h"
#include "core/file_io.h"
#include "pipelines/synth/camera_path.h"
#include "pipelines/synth/writer.h"
#include "tests/test_util.h"

namespace fs = std::filesystem;

namespace mvs2 {
namespace synth {
namespace {

SynthOptions SmallOptions() {
  SynthOptions o;
  o.num_views = 8;
  o.width = 320;
  o.height = 240;
  o.supersample = 1;  // the ground-truth tests need no anti-aliasing
  o.num_sparse_points = 3000;
  o.num_gt_points = 20000;
  o.verbose = false;
  return o;
}

// One small render (8 views at 320x240) shared by the tests that only read it.
const SynthResult& SmallScene() {
  static const SynthResult result = RenderScene(SmallOptions());
  return result;
}

TEST(SynthRender, SmallSceneRendersInSeconds) {
  SynthOptions o = SmallOptions();
  o.supersample = 2;
  const SynthResult r = RenderScene(o);
  std::cout << "8 views at 320x240, supersample 2: render " << r.render_seconds << " s, all ground truth "
            << r.total_seconds << " s" << std::endl;
  // Generous for a loaded 2-core machine; a broken BVH or culling would take minutes.
  EXPECT_LT(r.total_seconds, 60.0);
  ASSERT_EQ(r.views.size(), 8u);
}

TEST(SynthRender, SparsePointsLandOnPixelsWithTheirDepth) {
  const SynthResult& r = SmallScene();
  ASSERT_GT(r.sparse_points.size(), 1000u);
  std::vector<double> errors;
  for (const SurfacePoint& p : r.sparse_points) {
    ASSERT_GE(p.views.size(), 2u);
    for (size_t t = 0; t < p.views.size(); ++t) {
      const RenderedView& v = r.views[p.views[t]];
      const Eigen::Vector3d Xc = v.view.pose.apply(p.xyz);
      const Eigen::Vector2d pixel = v.view.camera.project(Xc);
      EXPECT_NEAR((pixel - p.pixels[t]).norm(), 0, 1e-9);
      // Exactly: the ray through the projection meets the surface at the point's depth.
      SurfaceHit hit;
      ASSERT_TRUE(r.scene->Intersect(PixelRay(v.view, pixel), 0, 1e30, &hit));
      EXPECT_NEAR((v.view.pose.R() * (hit.point - v.view.pose.center())).z(), Xc.z(), 1e-6 * Xc.z());
      // The depth map holds the depth at its pixel's sample point, the point lies anywhere around it.
      const Eigen::Vector2i cr = ImagePointToMapPixel(pixel);
      if (!v.depth.InBounds(cr.y(), cr.x())) continue;
      const float gt = v.depth.at(cr.y(), cr.x());
      ASSERT_GT(gt, 0) << "a visible point's pixel has no ground-truth depth";
      errors.push_back(std::abs(gt - Xc.z()) / Xc.z());
    }
  }
  std::sort(errors.begin(), errors.end());
  // Small slope differences within a pixel, and a few points at depth discontinuities.
  EXPECT_LT(errors[errors.size() / 2], 1e-2);
  EXPECT_LT(errors[errors.size() * 90 / 100], 5e-2);
}

TEST(SynthRender, DepthAndNormalsMatchABruteForceRayCast) {
  const SynthResult& r = SmallScene();
  std::mt19937_64 rng(3);
  int surfaces = 0;
  for (const RenderedView& v : r.views) {
    const Eigen::Matrix3d R = v.view.pose.R();
    for (int k = 0; k < 150; ++k) {
      const int row = static_cast<int>(UniformUnit(rng) * v.view.camera.height());
      const int col = static_cast<int>(UniformUnit(rng) * v.view.camera.width());
      const Ray ray = PixelRay(v.view, MapPixelToImagePoint(row, col));
      SurfaceHit hit;
      if (!r.scene->IntersectBruteForce(ray, 0, 1e30, &hit)) {
        EXPECT_EQ(v.depth.at(row, col), 0.0f);
        continue;
      }
      ++surfaces;
      const double z = (R * (hit.point - ray.origin)).z();
      EXPECT_NEAR(v.depth.at(row, col), z, 1e-6 * z) << v.view.name << " (" << col << ", " << row << ")";
      const Eigen::Vector3d n = R * hit.normal;
      EXPECT_GT(n.cast<float>().dot(v.normal.normal(row, col)), 0.99999f);
      EXPECT_LT(n.dot(R * ray.dir), 0) << "normals face the camera";
    }
  }
  EXPECT_GT(surfaces, 1000);
}

TEST(SynthRender, DensePointsAreOnSurfacesInTheRegionAndSeenTwice) {
  const SynthResult& r = SmallScene();
  ASSERT_GT(r.gt_points.size(), 10000u);
  for (size_t k = 0; k < r.gt_points.size(); k += 37) {
    const SurfacePoint& p = r.gt_points[k];
    EXPECT_TRUE(r.scene->roi.contains(p.xyz));
    ASSERT_GE(p.views.size(), 2u);
    const Eigen::Vector3d center = r.views[p.views[1]].view.pose.center();
    EXPECT_GT(p.normal.dot(center - p.xyz), -1e-9) << "normal faces away from a viewer";
    Ray ray;
    ray.origin = center;
    ray.dir = (p.xyz - center).normalized();
    SurfaceHit hit;
    ASSERT_TRUE(r.scene->Intersect(ray, 0, 1e30, &hit));
    EXPECT_NEAR(hit.t, (p.xyz - center).norm(), 1e-6 * hit.t);
  }
}

TEST(SynthRender, OcclusionMasksAgreeWithTheOtherViewsDepth) {
  const SynthResult& r = SmallScene();
  ASSERT_EQ(r.occlusions.size(), r.views.size() * 2);
  size_t visible_ok = 0, visible = 0, hidden_ok = 0, hidden = 0, outside = 0;
  for (const OcclusionMask& m : r.occlusions) {
    const RenderedView& ref = r.views[m.ref];
    const RenderedView& src = r.views[m.src];
    const Pose ref_to_src = src.view.pose.compose(ref.view.pose.inverse());
    for (int row = 0; row < ref.view.camera.height(); ++row) {
      for (int col = 0; col < ref.view.camera.width(); ++col) {
        const uint8_t code = m.mask[row * ref.view.camera.width() + col];
        const float d = ref.depth.at(row, col);
        EXPECT_EQ(code == kOccBackground, d <= 0);
        if (code != kOccVisible && code != kOccHidden) {
          outside += code == kOccOutside ? 1 : 0;
          continue;
        }
        const Eigen::Vector3d Xs = ref_to_src.apply(ref.view.camera.unproject(MapPixelToImagePoint(row, col), d));
        const Eigen::Vector2d q = src.view.camera.project(Xs);
        // The mask is exact at the projection; the depth map is sampled at its pixels' points, so look at the 3x3
        // neighbourhood: a visible point matches one of them, a hidden one has something in front in one.
        bool matches = false, in_front = false;
        for (int dr = -1; dr <= 1; ++dr) {
          for (int dc = -1; dc <= 1; ++dc) {
            const Eigen::Vector2i qc = ImagePointToMapPixel(q);
            const int sr = qc.y() + dr, sc = qc.x() + dc;
            if (!src.depth.InBounds(sr, sc)) continue;
            const float ds = src.depth.at(sr, sc);
            matches |= std::abs(ds - Xs.z()) < 0.03 * Xs.z();  // far ground is grazing: depth varies fast
            in_front |= ds > 0 && ds < Xs.z() * 0.999;
          }
        }
        if (code == kOccVisible) {
          ++visible;
          visible_ok += matches ? 1 : 0;
        } else {
          ++hidden;
          hidden_ok += in_front ? 1 : 0;
        }
      }
    }
  }
  EXPECT_GT(visible, 50000u);
  EXPECT_GT(hidden, 500u) << "the scene should have occlusions between neighbouring views";
  EXPECT_GT(outside, 100u);
  EXPECT_GT(visible_ok, visible * 99 / 100);
  EXPECT_GT(hidden_ok, hidden * 99 / 100);
}

TEST(SynthRender, SameBytesWhateverTheThreadCount) {
  SynthOptions o = SmallOptions();
  o.num_views = 3;
  o.width = 96;
  o.height = 72;
  o.num_gt_points = 5000;
  o.brightness_jitter = 0.2;
  o.noise_sigma = 2.0;
  o.num_threads = 1;
  test::TempDir dir;
  WriteSynthScene(RenderScene(o), dir / "one");
  o.num_threads = 3;
  WriteSynthScene(RenderScene(o), dir / "three");
  size_t files = 0;
  for (const auto& entry : fs::recursive_directory_iterator(dir / "one")) {
    if (!entry.is_regular_file()) continue;
    const std::string relative = fs::relative(entry.path(), dir / "one").string();
    ASSERT_TRUE(fs::exists(dir / ("three/" + relative))) << relative;
    EXPECT_EQ(ReadFile(entry.path().string()), ReadFile(dir / ("three/" + relative))) << relative;
    ++files;
  }
  EXPECT_GE(files, 3u * 3 + 3 + 2 + 1 + 3 * 2 + 1);
  // A different seed changes the images.
  o.seed = 2;
  const SynthResult other = RenderScene(o);
  EXPECT_NE(ReadFile(dir / "one/images/0001.png"), "");
  o.seed = 1;
  EXPECT_NE(other.views[0].rgb, RenderScene(o).views[0].rgb);
}

double SrgbByteToLinear(uint8_t v) { return SrgbToLinear(v / 255.0); }

TEST(SynthRender, BrightnessJitterAndNoiseAreWhatTheOptionsSay) {
  SynthOptions o = SmallOptions();
  o.num_views = 4;
  o.width = 96;
  o.height = 72;
  o.num_sparse_points = 0;
  o.num_gt_points = 0;
  o.occlusion_neighbors = 0;
  const SynthResult plain = RenderScene(o);
  o.brightness_jitter = 0.3;
  const SynthResult jittered = RenderScene(o);
  o.brightness_jitter = 0.0;
  o.noise_sigma = 5.0;
  const SynthResult noisy = RenderScene(o);
  bool some_gain_differs = false;
  for (size_t v = 0; v < plain.views.size(); ++v) {
    EXPECT_EQ(plain.views[v].gain, 1.0);
    const double gain = jittered.views[v].gain;
    EXPECT_GE(gain, 0.7);
    EXPECT_LE(gain, 1.3);
    some_gain_differs |= std::abs(gain - 1.0) > 0.05;
    // Linear intensities scale by the gain (unsaturated pixels; 8-bit rounding aside).
    double sum_plain = 0, sum_jittered = 0, sum_diff = 0, sum_diff_sq = 0;
    size_t n = 0;
    for (size_t i = 0; i < plain.views[v].rgb.size(); ++i) {
      const uint8_t a = plain.views[v].rgb[i];
      if (a < 20 || a > 180) continue;
      sum_plain += SrgbByteToLinear(a);
      sum_jittered += SrgbByteToLinear(jittered.views[v].rgb[i]);
      const double diff = static_cast<double>(noisy.views[v].rgb[i]) - a;
      sum_diff += diff;
      sum_diff_sq += diff * diff;
      ++n;
    }
    ASSERT_GT(n, 5000u);
    EXPECT_NEAR(sum_jittered / sum_plain, gain, 0.01 * gain);
    const double mean = sum_diff / n;
    EXPECT_NEAR(mean, 0.0, 0.3);
    EXPECT_NEAR(std::sqrt(sum_diff_sq / n - mean * mean), 5.0, 0.4);  // rounding adds 1/12 in variance
  }
  EXPECT_TRUE(some_gain_differs);
}

TEST(SynthRender, EveryPathAndSceneSeesTheObjects) {
  for (const std::string scene : {"objects", "blocks", "terrain"}) {
    for (const std::string& path : CameraPathKinds()) {
      SynthOptions o;
      o.scene = scene;
      o.path = path;
      o.num_views = 6;
      o.width = 64;
      o.height = 48;
      o.supersample = 1;
      // A street of 6 views sees a short stretch of a scene that reaches a view's width past both ends (and a
      // facade higher than they look): the candidates spread over it all, so it needs more for the same count.
      o.num_sparse_points = path == "street" ? 1600 : 400;
      o.num_gt_points = 0;
      o.occlusion_neighbors = 1;
      o.verbose = false;
      const SynthResult r = RenderScene(o);  // throws when a view misses the objects
      for (const RenderedView& v : r.views) {
        EXPECT_GT(v.object_fraction, 0.05) << scene << "/" << path << " " << v.view.name;
        // A street's camera looks at the target's line straight across from it.
        Eigen::Vector3d look_at = r.scene->target;
        if (path == "street") look_at.x() = v.view.pose.center().x();
        const Eigen::Vector3d target = v.view.pose.apply(look_at);
        ASSERT_GT(target.z(), 0);
        EXPECT_TRUE(v.view.camera.InImage(v.view.camera.project(target)));
        // Cameras stay inside the backdrop, above the ground.
        EXPECT_GT(v.view.pose.center().z(), 0);
      }
      EXPECT_GT(r.sparse_points.size(), 100u) << scene << "/" << path;
    }
  }
}

// A street: the scene runs along the line of cameras, a longer sequence makes a longer street at the same step,
// and each part is seen only by the cameras near it, so the two ends share no point.
TEST(SynthRender, StreetEndsShareNoPointAndTheStreetGrowsWithTheViews) {
  SynthOptions o;
  o.path = "street";
  o.num_views = 30;
  o.width = 64;
  o.height = 48;
  o.supersample = 1;
  o.num_sparse_points = 3000;
  o.num_gt_points = 6000;
  o.occlusion_neighbors = 1;
  o.verbose = false;
  const SynthResult r = RenderScene(o);
  const int n = o.num_views;
  const Eigen::Vector3d first = r.views.front().view.pose.center(), last = r.views.back().view.pose.center();
  const double length = (last - first).norm();
  // The evaluation region covers the whole line of cameras and more.
  EXPECT_LT(r.scene->roi.min().x(), first.x());
  EXPECT_GT(r.scene->roi.max().x(), last.x());
  for (const std::vector<SurfacePoint>* points : {&r.gt_points, &r.sparse_points}) {
    ASSERT_GT(points->size(), 500u);
    int seen_by_first = 0, seen_by_last = 0;
    size_t most_views = 0;
    for (const SurfacePoint& p : *points) {
      const bool by_first = std::find(p.views.begin(), p.views.end(), 0u) != p.views.end();
      const bool by_last = std::find(p.views.begin(), p.views.end(), static_cast<uint32_t>(n - 1)) != p.views.end();
      ASSERT_FALSE(by_first && by_last) << "a point at " << p.xyz.transpose() << " is seen by both ends";
      seen_by_first += by_first;
      seen_by_last += by_last;
      most_views = std::max(most_views, p.views.size());
    }
    EXPECT_GT(seen_by_first, 10);
    EXPECT_GT(seen_by_last, 10);
    EXPECT_LT(most_views, static_cast<size_t>(n / 2)) << "a point is seen by most of the street";
  }
  // Twice the views: the same step, twice the length, a longer scene.
  SynthOptions longer = o;
  longer.num_views = 2 * n - 1;
  const SynthSetup setup = MakeSetup(longer);
  EXPECT_NEAR((setup.views[1].pose.center() - setup.views[0].pose.center()).norm(), length / (n - 1), 1e-9);
  EXPECT_NEAR((setup.views.back().pose.center() - setup.views.front().pose.center()).norm(), 2 * length, 1e-9);
  EXPECT_GT(setup.scene->roi.sizes().x(), r.scene->roi.sizes().x() + 0.9 * length);
  EXPECT_GT(setup.scene->size(), r.scene->size());
}

TEST(SynthRender, WrittenModelReadsBackWithTracksAndMaps) {
  const SynthResult& r = SmallScene();
  test::TempDir dir;
  WriteSynthScene(r, dir.path());
  const colmap::Reconstruction model = colmap::ReadSparseModel(dir / "sparse");
  ASSERT_EQ(model.images.size(), r.views.size());
  ASSERT_EQ(model.points3D.size(), r.sparse_points.size());
  EXPECT_NO_THROW(model.Check("read back"));
  EXPECT_EQ(model.cameras.at(1), r.views[0].view.camera);
  const ViewSet views = colmap::ToViewSet(model);
  for (size_t i = 0; i < views.size(); ++i) {
    EXPECT_EQ(views[i].name, r.views[i].view.name);
    EXPECT_NEAR((views[i].pose.center() - r.views[i].view.pose.center()).norm(), 0, 1e-9);
    const DepthMap depth = colmap::ReadDepthMap(dir / ("gt/depth/" + views[i].name + ".bin"));
    EXPECT_EQ(depth.data(), r.views[i].depth.data());
    const NormalMap normal = colmap::ReadNormalMap(dir / ("gt/normal/" + views[i].name + ".bin"));
    EXPECT_EQ(normal.data(), r.views[i].normal.data());
  }
  const std::vector<FusedPoint> points = colmap::ReadFusedPly(dir / "gt/points.ply");
  ASSERT_EQ(points.size(), r.gt_points.size());
  EXPECT_EQ(points[5].visibility, r.gt_points[5].views);
  const std::string json = ReadFile(dir / "scene.json");
  EXPECT_NE(json.find("\"bbox_arg\""), std::string::npos);
  EXPECT_NE(json.find("\"occlusion_pairs\": [[\"0001.png\", \"0002.png\"]"), std::string::npos) << json;
  EXPECT_TRUE(fs::exists(dir / ("gt/occlusion/" + OcclusionMaskName("0001.png", "0002.png"))));
  EXPECT_TRUE(fs::exists(dir / "images/0008.png"));
}

TEST(SynthRender, TexturedMeshScene) {
  const std::string data = test::SharedDataDir();
  if (data.empty()) GTEST_SKIP() << "../shared/data is absent: the spot mesh test needs meshes/spot";
  const std::string spot = data + "/meshes/spot/";
  SynthOptions o;
  o.scene = "mesh";
  o.mesh_path = spot + "spot_triangulated.obj";
  o.texture_path = spot + "spot_texture.png";
  o.path = "hemisphere";
  o.num_views = 4;
  o.width = 96;
  o.height = 72;
  o.supersample = 1;
  o.num_gt_points = 3000;
  o.verbose = false;
  const SynthResult r = RenderScene(o);
  std::mt19937_64 rng(2);
  for (const RenderedView& v : r.views) {
    EXPECT_GT(v.object_fraction, 0.05);
    for (int k = 0; k < 40; ++k) {
      const int row = static_cast<int>(UniformUnit(rng) * 72), col = static_cast<int>(UniformUnit(rng) * 96);
      const Ray ray = PixelRay(v.view, MapPixelToImagePoint(row, col));
      SurfaceHit hit;
      if (!r.scene->IntersectBruteForce(ray, 0, 1e30, &hit)) {
        EXPECT_EQ(v.depth.at(row, col), 0.0f);
        continue;
      }
      const double z = (v.view.pose.R() * (hit.point - ray.origin)).z();
      EXPECT_NEAR(v.depth.at(row, col), z, 1e-6 * z);
    }
  }
  EXPECT_GT(r.gt_points.size(), 1000u);
}

TEST(SynthRender, BadOptionsNameTheField) {
  auto message = [](const SynthOptions& o) {
    try {
      o.Check();
    } catch (const Error& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  SynthOptions o;
  o.scene = "teapot";
  EXPECT_NE(message(o).find("unknown scene 'teapot'"), std::string::npos);
  o = SynthOptions();
  o.path = "spiral";
  EXPECT_NE(message(o).find("unknown camera path 'spiral'"), std::string::npos);
  o = SynthOptions();
  o.scene = "mesh";
  EXPECT_NE(message(o).find("mesh_path"), std::string::npos);
  o = SynthOptions();
  o.supersample = 0;
  EXPECT_NE(message(o).find("supersample"), std::string::npos);
  o = SynthOptions();
  o.num_views = 1;
  EXPECT_NE(message(o).find("num_views"), std::string::npos);
  EXPECT_EQ(message(SynthOptions()), "");
}

}  // namespace
}  // namespace synth
}  // namespace mvs2
