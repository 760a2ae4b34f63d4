#include "pipelines/synth/geometry.h"

#include <cmath>
#include <fstream>
#include <memory>

#include <gtest/gtest.h>

#include "core/error.h"
#include "pipelines/synth/camera_path.h"
#include "pipelines/synth/texture.h"
#include "tests/test_util.h"

namespace mvs2 {
namespace synth {
namespace {

Ray MakeRay(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir) {
  Ray ray;
  ray.origin = origin;
  ray.dir = dir.normalized();
  return ray;
}

TEST(SynthGeometry, AnalyticHitsAtKnownPoints) {
  SurfaceHit hit;
  const Sphere sphere(Eigen::Vector3d(1, 2, 3), 0.5);
  ASSERT_TRUE(sphere.Intersect(MakeRay({1, 2, 10}, {0, 0, -1}), 0, 1e9, &hit));
  EXPECT_NEAR(hit.t, 6.5, 1e-12);
  EXPECT_NEAR((hit.normal - Eigen::Vector3d(0, 0, 1)).norm(), 0, 1e-12);
  // From inside, the far side is hit and the normal faces the origin.
  ASSERT_TRUE(sphere.Intersect(MakeRay({1, 2, 3}, {1, 0, 0}), 0, 1e9, &hit));
  EXPECT_NEAR(hit.t, 0.5, 1e-12);
  EXPECT_LT(hit.normal.dot(Eigen::Vector3d(1, 0, 0)), 0);
  EXPECT_FALSE(sphere.Intersect(MakeRay({1, 2, 10}, {0, 0, -1}), 0, 6.0, &hit));

  const Box box(Eigen::Vector3d(0, 0, 1), Eigen::Vector3d(1, 2, 1), M_PI / 2);  // rotated: x half 2, y half 1
  ASSERT_TRUE(box.Intersect(MakeRay({5, 0, 1}, {-1, 0, 0}), 0, 1e9, &hit));
  EXPECT_NEAR(hit.t, 3.0, 1e-9);
  EXPECT_NEAR(hit.normal.x(), 1.0, 1e-9);
  ASSERT_TRUE(box.Intersect(MakeRay({0, 5, 1}, {0, -1, 0}), 0, 1e9, &hit));
  EXPECT_NEAR(hit.t, 4.0, 1e-9);

  const Cylinder cylinder(Eigen::Vector3d(0, 0, 0), 1.0, 2.0);
  ASSERT_TRUE(cylinder.Intersect(MakeRay({0.5, 0, 5}, {0, 0, -1}), 0, 1e9, &hit));
  EXPECT_NEAR(hit.t, 3.0, 1e-12);  // top cap
  ASSERT_TRUE(cylinder.Intersect(MakeRay({3, 0, 1}, {-1, 0, 0}), 0, 1e9, &hit));
  EXPECT_NEAR(hit.t, 2.0, 1e-12);  // side
  EXPECT_FALSE(cylinder.Intersect(MakeRay({3, 0, 2.5}, {-1, 0, 0}), 0, 1e9, &hit));

  const Disc disc(Eigen::Vector3d(0, 0, 0), 2.0);
  ASSERT_TRUE(disc.Intersect(MakeRay({1, 1, 1}, {0, 0, -1}), 0, 1e9, &hit));
  EXPECT_NEAR(hit.t, 1.0, 1e-12);
  EXPECT_FALSE(disc.Intersect(MakeRay({2, 2, 1}, {0, 0, -1}), 0, 1e9, &hit));

  const CylinderWall wall(4.0, 3.0);
  ASSERT_TRUE(wall.Intersect(MakeRay({0, 0, 1}, {0, 1, 0}), 0, 1e9, &hit));
  EXPECT_NEAR(hit.t, 4.0, 1e-12);
  EXPECT_NEAR(hit.normal.y(), -1.0, 1e-12);
  EXPECT_FALSE(wall.Intersect(MakeRay({0, 0, 1}, {0, 1, 10}), 0, 1e9, &hit));  // over the top

  // A facade: x in [-1, 9], z in [0, 3], at y = 2, hit from either side.
  const Rectangle facade(Eigen::Vector3d(-1, 2, 0), Eigen::Vector3d(10, 0, 0), Eigen::Vector3d(0, 0, 3), "facade_wall");
  ASSERT_TRUE(facade.Intersect(MakeRay({8, -1, 2.5}, {0, 1, 0}), 0, 1e9, &hit));
  EXPECT_NEAR(hit.t, 3.0, 1e-12);
  EXPECT_NEAR((hit.point - Eigen::Vector3d(8, 2, 2.5)).norm(), 0, 1e-12);
  EXPECT_NEAR(hit.normal.y(), -1.0, 1e-12);
  ASSERT_TRUE(facade.Intersect(MakeRay({0, 5, 1}, {0, -1, 0}), 0, 1e9, &hit));
  EXPECT_NEAR(hit.normal.y(), 1.0, 1e-12);
  EXPECT_FALSE(facade.Intersect(MakeRay({9.5, -1, 1}, {0, 1, 0}), 0, 1e9, &hit));  // past its end
  EXPECT_FALSE(facade.Intersect(MakeRay({0, -1, 3.5}, {0, 1, 0}), 0, 1e9, &hit));  // over its top
  EXPECT_FALSE(facade.Intersect(MakeRay({0, -1, 1}, {0, 1, 0}), 0, 2.9, &hit));    // beyond t_max
  EXPECT_THROW(Rectangle(Eigen::Vector3d::Zero(), Eigen::Vector3d(1, 0, 0), Eigen::Vector3d(1, 1, 0), "bad"), Error);
}

// Samples of convex shapes lie on their surface: a ray from outside along -normal meets the shape there.
TEST(SynthGeometry, SamplesLieOnTheSurfaceWithOutwardNormals) {
  std::vector<std::unique_ptr<Shape>> shapes;
  shapes.push_back(std::make_unique<Sphere>(Eigen::Vector3d(0.3, -0.2, 1.0), 0.7));
  shapes.push_back(std::make_unique<Box>(Eigen::Vector3d(0.1, 0.2, 0.5), Eigen::Vector3d(0.4, 0.3, 0.5), 0.7));
  shapes.push_back(std::make_unique<Cylinder>(Eigen::Vector3d(0, 0, 0), 0.5, 1.5));
  shapes.push_back(std::make_unique<Rectangle>(Eigen::Vector3d(-2, 1, 0), Eigen::Vector3d(4, 0, 0),
                                               Eigen::Vector3d(0, 0, 1.5), "facade_wall"));
  std::mt19937_64 rng(5);
  for (const auto& shape : shapes) {
    for (int k = 0; k < 500; ++k) {
      Eigen::Vector3d p, n;
      shape->Sample(rng, &p, &n);
      EXPECT_NEAR(n.norm(), 1.0, 1e-12);
      EXPECT_TRUE(shape->Bounds().contains(p)) << shape->ToJson();
      SurfaceHit hit;
      ASSERT_TRUE(shape->Intersect(MakeRay(p + n, -n), 0, 1e9, &hit)) << shape->ToJson();
      EXPECT_NEAR((hit.point - p).norm(), 0.0, 1e-9) << shape->ToJson();
    }
  }
}

TEST(SynthGeometry, AreasMatchMonteCarloOfTheBounds) {
  // A mesh's area is the sum of its triangles: a flat height field of size s has top area s^2.
  auto field = MakeHeightField(Eigen::Vector3d(0, 0, 0), 2.0, 0.5, 16, 3);
  EXPECT_GT(field->Area(), 4.0);
  EXPECT_LT(field->Area(), 4.0 + 4 * 2.0 * 0.5 + 2.0);  // top (bumps add a little) + skirts
  EXPECT_NEAR(Sphere(Eigen::Vector3d::Zero(), 1).Area(), 4 * M_PI, 1e-12);
  EXPECT_NEAR(Box(Eigen::Vector3d::Zero(), Eigen::Vector3d(1, 2, 3), 0.3).Area(), 8 * (2 + 6 + 3), 1e-12);
}

TEST(SynthGeometry, BvhFindsTheSameHitsAsBruteForce) {
  auto field = MakeHeightField(Eigen::Vector3d(0.2, -0.1, 0), 1.5, 0.6, 40, 11);
  ASSERT_GT(field->NumTriangles(), 3000u);
  std::mt19937_64 rng(9);
  int hits = 0;
  for (int k = 0; k < 2000; ++k) {
    const Eigen::Vector3d origin(4 * (UniformUnit(rng) - 0.5), 4 * (UniformUnit(rng) - 0.5), 1.5 + UniformUnit(rng));
    const Eigen::Vector3d target(1.6 * (UniformUnit(rng) - 0.5), 1.6 * (UniformUnit(rng) - 0.5), 0.3 * UniformUnit(rng));
    const Ray ray = MakeRay(origin, target - origin);
    SurfaceHit a, b;
    const bool found_a = field->Intersect(ray, 0, 1e9, &a);
    const bool found_b = field->IntersectBruteForce(ray, 0, 1e9, &b);
    ASSERT_EQ(found_a, found_b) << "ray " << k;
    if (!found_a) continue;
    ++hits;
    EXPECT_EQ(a.t, b.t);
    EXPECT_EQ(a.normal, b.normal);
  }
  EXPECT_GT(hits, 1500);
}

TEST(SynthGeometry, ReadsObjWithUvsAndRejectsBadIndices) {
  test::TempDir dir;
  {
    std::ofstream out(dir / "quad.obj");
    out << "# a unit quad\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nf 1/1 2/2 3/3 4/4\n";
  }
  const ObjMesh mesh = ReadObj(dir / "quad.obj");
  ASSERT_EQ(mesh.faces.size(), 2u);
  ASSERT_EQ(mesh.vertices.size(), 4u);
  ASSERT_EQ(mesh.uvs.size(), 4u);
  TriangleMesh triangles(mesh.vertices, mesh.faces, mesh.uvs, "mesh");
  SurfaceHit hit;
  ASSERT_TRUE(triangles.Intersect(MakeRay({0.25, 0.75, 1}, {0, 0, -1}), 0, 1e9, &hit));
  EXPECT_NEAR(hit.uv.x(), 0.25, 1e-12);
  EXPECT_NEAR(hit.uv.y(), 0.75, 1e-12);
  EXPECT_NEAR(triangles.Area(), 1.0, 1e-12);
  {
    std::ofstream out(dir / "bad.obj");
    out << "v 0 0 0\nv 1 0 0\nf 1 2 3\n";
  }
  try {
    ReadObj(dir / "bad.obj");
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("bad.obj:3"), std::string::npos) << e.what();
  }
  EXPECT_THROW(ReadObj(dir / "missing.obj"), Error);
}

TEST(SynthCameraPath, PathsHaveTheirShapeAndLookAtTheTarget) {
  CameraPathSpec spec;
  spec.target = Eigen::Vector3d(0.1, -0.2, 0.5);
  spec.distance = 5.0;
  spec.num_views = 12;
  for (const std::string& kind : CameraPathKinds()) {
    spec.kind = kind;
    const std::vector<Pose> poses = MakeCameraPath(spec);
    ASSERT_EQ(poses.size(), 12u);
    double previous_distance = 1e9;
    for (size_t i = 0; i < poses.size(); ++i) {
      // A street's camera looks at the point of the target's line straight across from it.
      Eigen::Vector3d target = spec.target;
      if (kind == "street") target.x() = poses[i].center().x();
      const Eigen::Vector3d offset = poses[i].center() - target;
      const double distance = offset.norm();
      const double elevation = std::asin(offset.z() / distance) * 180 / M_PI;
      // The target is straight ahead and the image's up is world up.
      EXPECT_NEAR(poses[i].apply(target).head<2>().norm(), 0.0, 1e-9) << kind;
      EXPECT_GT(poses[i].apply(target).z(), 0) << kind;
      EXPECT_LT((poses[i].R() * Eigen::Vector3d::UnitZ()).y(), 0) << kind << ": world up must point up in the image";
      if (kind == "ring") {
        EXPECT_NEAR(distance, 5.0, 1e-9);
        EXPECT_NEAR(elevation, spec.elevation_deg, 1e-9);
      } else if (kind == "hemisphere") {
        EXPECT_NEAR(distance, 5.0, 1e-9);
        EXPECT_GE(elevation, spec.min_elevation_deg);
        EXPECT_LE(elevation, spec.max_elevation_deg);
      } else if (kind == "street") {
        EXPECT_NEAR(distance, 5.0, 1e-9);
        EXPECT_NEAR(elevation, spec.elevation_deg, 1e-9);
        // Sideways: the viewing direction is across the line of cameras (+X), towards +Y.
        EXPECT_NEAR(poses[i].viewing_direction().x(), 0.0, 1e-12);
        EXPECT_GT(poses[i].viewing_direction().y(), 0.5);
      } else {
        EXPECT_LT(distance, previous_distance) << "forward path must approach the target";
        previous_distance = distance;
      }
    }
    if (kind == "street") {
      // On one line along +X, a fixed step apart, centred on the target.
      EXPECT_NEAR(spec.StreetStep(), 0.6, 1e-12);
      EXPECT_NEAR(spec.StreetLength(), 0.6 * 11, 1e-12);
      for (size_t i = 0; i < poses.size(); ++i) {
        const Eigen::Vector3d from_first = poses[i].center() - poses[0].center();
        EXPECT_NEAR(from_first.x(), 0.6 * i, 1e-9);
        EXPECT_NEAR(from_first.tail<2>().norm(), 0.0, 1e-9);
      }
      EXPECT_NEAR(0.5 * (poses.front().center().x() + poses.back().center().x()), spec.target.x(), 1e-9);
      CameraPathSpec wider = spec;
      wider.street_step = 0.25;
      EXPECT_NEAR((MakeCameraPath(wider)[1].center() - MakeCameraPath(wider)[0].center()).norm(), 0.25, 1e-12);
      wider.street_step = -1;
      EXPECT_THROW(MakeCameraPath(wider), Error);
    }
    if (kind == "ring") {
      // Evenly spaced: neighbouring centres all equally far apart.
      const double step = (poses[1].center() - poses[0].center()).norm();
      for (size_t i = 1; i < poses.size(); ++i) {
        EXPECT_NEAR((poses[i].center() - poses[i - 1].center()).norm(), step, 1e-9);
      }
    }
  }
  spec.kind = "spiral";
  EXPECT_THROW(MakeCameraPath(spec), Error);
}

TEST(SynthTexture, SolidTextureIsDeterministicVariedAndSeeded) {
  SolidTextureParams params;
  params.seed = 4;
  const SolidTexture a(params);
  params.seed = 5;
  const SolidTexture b(params);
  double sum = 0, sum_sq = 0;
  int differ = 0;
  const int n = 4000;
  std::mt19937_64 rng(1);
  for (int k = 0; k < n; ++k) {
    const Eigen::Vector3d p(3 * UniformUnit(rng), 3 * UniformUnit(rng), 3 * UniformUnit(rng));
    const Eigen::Vector3d color = a.Albedo(p);
    EXPECT_EQ(color, a.Albedo(p));
    EXPECT_TRUE((color.array() >= 0).all() && (color.array() <= 1).all());
    const double grey = color.mean();
    sum += grey;
    sum_sq += grey * grey;
    differ += (color - b.Albedo(p)).norm() > 1e-3 ? 1 : 0;
  }
  const double mean = sum / n;
  const double stddev = std::sqrt(sum_sq / n - mean * mean);
  EXPECT_GT(stddev, 0.1) << "texture contrast too low for feature matching";
  EXPECT_GT(differ, n * 9 / 10);
}

TEST(SynthTexture, ImageTextureBilinearLookup) {
  // 2x1 texture: left black, right white. u = 0.5 sits between the texel centres.
  ImageTexture texture(2, 1, {Eigen::Vector3f(0, 0, 0), Eigen::Vector3f(1, 1, 1)});
  EXPECT_NEAR(texture.Lookup(Eigen::Vector2d(0.25, 0.5)).x(), 0.0, 1e-12);
  EXPECT_NEAR(texture.Lookup(Eigen::Vector2d(0.75, 0.5)).x(), 1.0, 1e-12);
  EXPECT_NEAR(texture.Lookup(Eigen::Vector2d(0.5, 0.5)).x(), 0.5, 1e-12);
  EXPECT_THROW(ImageTexture::Load("/nonexistent/texture.png"), Error);
}

}  // namespace
}  // namespace synth
}  // namespace mvs2
