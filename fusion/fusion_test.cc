#include "fusion/fusion.h"

#include <cmath>

#include <gtest/gtest.h>

#include "core/depth_geometry.h"
#include "core/error.h"
#include "tests/test_util.h"

namespace mvs2 {
namespace fusion {
namespace {

// A sphere of radius 1 at the origin on the ground plane z = -1, seen by a ring of cameras; exact depth,
// normals and colours by analytic ray casting.
constexpr double kRadius = 1.0;
constexpr double kGround = -1.0;
constexpr int kWidth = 96, kHeight = 72;

double SurfaceDistance(const Eigen::Vector3d& X) {
  return std::min(std::abs(X.norm() - kRadius), std::abs(X.z() - kGround));
}

Eigen::Vector3d SurfaceNormal(const Eigen::Vector3d& X) {
  return std::abs(X.norm() - kRadius) < std::abs(X.z() - kGround) ? X.normalized() : Eigen::Vector3d(0, 0, 1);
}

Eigen::Vector3f Texture(const Eigen::Vector3d& X) {
  return Eigen::Vector3f(127 + 100 * std::sin(7 * X.x()), 127 + 100 * std::sin(5 * X.y() + 1),
                         127 + 100 * std::cos(6 * X.z()));
}

// Distance along the ray to the nearest surface, or -1.
double Intersect(const Eigen::Vector3d& origin, const Eigen::Vector3d& dir) {
  double best = -1;
  const double b = origin.dot(dir), c = origin.squaredNorm() - kRadius * kRadius, disc = b * b - c;
  if (disc >= 0) {
    const double s = -b - std::sqrt(disc);
    if (s > 0) best = s;
  }
  if (dir.z() < -1e-9) {
    const double s = (kGround - origin.z()) / dir.z();
    // The ground is a 6 x 6 square so that depth stays bounded.
    const Eigen::Vector3d hit = origin + s * dir;
    if (s > 0 && std::abs(hit.x()) < 3 && std::abs(hit.y()) < 3 && (best < 0 || s < best)) best = s;
  }
  return best;
}

struct Scene {
  ViewSet views;
  std::vector<ViewMaps> maps;
};

Scene MakeScene(int num_views) {
  Scene scene;
  for (int v = 0; v < num_views; ++v) {
    const double angle = 2 * M_PI * v / num_views;
    View view;
    view.name = "view" + std::to_string(v) + ".png";
    view.camera = Camera::Pinhole(kWidth, kHeight, 80, 80, kWidth / 2.0, kHeight / 2.0);
    view.pose = Pose::LookAt({4 * std::cos(angle), 4 * std::sin(angle), 1.5}, {0, 0, -0.3}, {0, 0, 1});
    view.depth_min = 1;
    view.depth_max = 10;
    ViewMaps maps;
    maps.depth.Resize(kWidth, kHeight);
    maps.normals.Resize(kWidth, kHeight);
    maps.image.Resize(kWidth, kHeight);
    const Eigen::Matrix3d R = view.pose.R();
    const Eigen::Vector3d C = view.pose.center();
    for (int r = 0; r < kHeight; ++r)
      for (int c = 0; c < kWidth; ++c) {
        const Eigen::Vector3d ray_cam = view.camera.ray(MapPixelToImagePoint(r, c));
        const Eigen::Vector3d dir = (R.transpose() * ray_cam).normalized();
        const double s = Intersect(C, dir);
        if (s < 0) continue;
        const Eigen::Vector3d X = C + s * dir;
        maps.depth.at(r, c) = static_cast<float>(view.pose.apply(X).z());
        maps.normals.set_normal(r, c, (R * SurfaceNormal(X)).cast<float>());
        const Eigen::Vector3f rgb = Texture(X);
        for (int ch = 0; ch < 3; ++ch) maps.image.at(r, c, ch) = static_cast<uint8_t>(std::lround(rgb[ch]));
      }
    scene.views.Add(view);
    scene.maps.push_back(std::move(maps));
  }
  return scene;
}

MapLoader LoaderFor(const Scene& scene) {
  return [&scene](int index) { return scene.maps.at(index); };
}

// Mean and largest distance of the points to the true surface, in units of the pixel footprint at 4 m.
std::pair<double, double> AccuracyInFootprints(const std::vector<FusedPoint>& points) {
  const double footprint = 4.0 / 80;
  double sum = 0, worst = 0;
  for (const FusedPoint& p : points) {
    const double d = SurfaceDistance(p.xyz.cast<double>()) / footprint;
    sum += d;
    worst = std::max(worst, d);
  }
  return {points.empty() ? 0 : sum / points.size(), worst};
}

TEST(Fusion, ExactDepthFusesOntoTheSurfaceAndCoversIt) {
  const Scene scene = MakeScene(8);
  FusionStats stats;
  const std::vector<FusedPoint> points =
      FuseDepthMaps(scene.views, LoaderFor(scene), FusionOptions(), &stats).ToPoints();
  ASSERT_GT(points.size(), 2000u);
  const auto [mean, worst] = AccuracyInFootprints(points);
  EXPECT_LT(mean, 0.01);
  EXPECT_LT(worst, 0.1);
  EXPECT_EQ(stats.num_points, points.size());
  EXPECT_EQ(stats.num_views, 8u);
  // Completeness: every surface point seen by three or more views has a fused point within two footprints.
  const double footprint = 4.0 / 80;
  int checked = 0, covered = 0;
  for (int v = 0; v < 8; v += 3) {
    const ViewMaps& maps = scene.maps[v];
    const View& view = scene.views[v];
    for (int r = 2; r < kHeight; r += 5)
      for (int c = 2; c < kWidth; c += 5) {
        if (!maps.depth.IsValid(r, c)) continue;
        const Eigen::Vector3d X = view.pose.inverse().apply(view.camera.unproject(MapPixelToImagePoint(r, c), maps.depth.at(r, c)));
        int seen = 0;
        for (size_t j = 0; j < scene.views.size(); ++j) {
          const Eigen::Vector3d Xj = scene.views[j].pose.apply(X);
          if (Xj.z() <= 0) continue;
          const Eigen::Vector2i cr = ImagePointToMapPixel(scene.views[j].camera.project(Xj));
          if (!scene.maps[j].depth.InBounds(cr.y(), cr.x())) continue;
          const float d = scene.maps[j].depth.at(cr.y(), cr.x());
          if (std::abs(d - Xj.z()) < 0.01 * Xj.z()) ++seen;
        }
        if (seen < 4) continue;  // a margin over min_num_pixels = 3 for pixel quantisation at grazing angles
        ++checked;
        double best = 1e9;
        for (const FusedPoint& p : points) best = std::min(best, (p.xyz.cast<double>() - X).norm());
        if (best < 2 * footprint) ++covered;
      }
  }
  ASSERT_GT(checked, 200);
  EXPECT_GT(static_cast<double>(covered) / checked, 0.98) << covered << " of " << checked;
}

TEST(Fusion, PointsCarryColourNormalAndVisibility) {
  const Scene scene = MakeScene(8);
  const std::vector<FusedPoint> points = FuseDepthMaps(scene.views, LoaderFor(scene), FusionOptions()).ToPoints();
  ASSERT_FALSE(points.empty());
  double colour_error = 0;
  size_t pairs = 0, pairs_seen = 0;
  for (const FusedPoint& p : points) {
    const Eigen::Vector3d X = p.xyz.cast<double>();
    colour_error += (p.rgb.cast<float>() - Texture(X)).cwiseAbs().maxCoeff();
    const double angle = std::acos(std::clamp(p.normal.cast<double>().dot(SurfaceNormal(X)), -1.0, 1.0));
    EXPECT_LT(angle, 5 * M_PI / 180) << X.transpose();
    ASSERT_GE(p.visibility.size(), 2u);  // 3 (min_num_pixels), or 2 where only two views could see it
    EXPECT_TRUE(std::is_sorted(p.visibility.begin(), p.visibility.end()));
    for (uint32_t v : p.visibility) {
      ASSERT_LT(v, scene.views.size());
      const Eigen::Vector3d Xv = scene.views[v].pose.apply(X);
      const Eigen::Vector2i cr = ImagePointToMapPixel(scene.views[v].camera.project(Xv));
      // The mean of the agreeing points may fall next to the pixel a view saw it at, across a silhouette.
      bool seen = false;
      for (int dr = -1; dr <= 1; ++dr)
        for (int dc = -1; dc <= 1; ++dc) {
          const int r = cr.y() + dr, c = cr.x() + dc;
          if (scene.maps[v].depth.InBounds(r, c))
            seen |= std::abs(scene.maps[v].depth.at(r, c) - Xv.z()) < 0.02 * Xv.z();
        }
      ++pairs;
      pairs_seen += seen ? 1 : 0;
    }
  }
  EXPECT_GT(static_cast<double>(pairs_seen) / pairs, 0.999) << pairs_seen << " of " << pairs;
  // The texture varies by up to ~10 levels per pixel footprint, and a point averages a few pixels.
  EXPECT_LT(colour_error / points.size(), 6.0);
}

TEST(Fusion, RandomOutliersAreRejected) {
  const Scene clean = MakeScene(8);
  Scene noisy = MakeScene(8);
  std::uniform_real_distribution<double> unit(0, 1);
  for (ViewMaps& maps : noisy.maps) {
    for (float& d : maps.depth.data()) {
      if (d > 0 && unit(test::Rng()) < 0.1) d = static_cast<float>(1 + 9 * unit(test::Rng()));
    }
  }
  for (const bool adaptive : {false, true}) {
    FusionOptions options;
    options.adaptive_min_num_pixels = adaptive;
    const auto clean_points = FuseDepthMaps(clean.views, LoaderFor(clean), options).ToPoints();
    const auto noisy_points = FuseDepthMaps(noisy.views, LoaderFor(noisy), options).ToPoints();
    const auto clean_accuracy = AccuracyInFootprints(clean_points);
    const auto noisy_accuracy = AccuracyInFootprints(noisy_points);
    size_t off_surface = 0;
    for (const FusedPoint& p : noisy_points) off_surface += SurfaceDistance(p.xyz.cast<double>()) > 0.02 ? 1 : 0;
    // The adaptive count lets a point that two views agree on through where the others see a surface clearly in
    // front of it; an outlier behind the surface looks the same, so a few more of these random ones survive
    // (about 0.1% of the points here, against none).
    EXPECT_LT(noisy_accuracy.first, clean_accuracy.first + (adaptive ? 0.05 : 0.01)) << "adaptive " << adaptive;
    EXPECT_LT(off_surface, noisy_points.size() / (adaptive ? 300 : 1000) + 1)
        << off_surface << " of " << noisy_points.size() << ", adaptive " << adaptive;
    EXPECT_GT(noisy_points.size(), clean_points.size() * 0.7);
  }
}

// The views of the ring in which X is inside the image and not hidden by a nearer surface.
int ViewsThatSee(const Scene& scene, const Eigen::Vector3d& X) {
  int seeing = 0;
  for (const View& view : scene.views) {
    const Eigen::Vector3d C = view.pose.center();
    const Eigen::Vector3d x = view.pose.apply(X);
    if (x.z() <= 0) continue;
    const Eigen::Vector2d uv = view.camera.project(x);
    if (uv.x() < 0 || uv.y() < 0 || uv.x() >= kWidth || uv.y() >= kHeight) continue;
    if (std::abs(Intersect(C, (X - C).normalized()) - (X - C).norm()) < 0.02) ++seeing;
  }
  return seeing;
}

TEST(Fusion, SurfacesThatOnlyTwoViewsSeeNeedOnlyThoseTwo) {
  // Behind the sphere, parts of the ground are hidden from all views of the ring but two.
  const Scene scene = MakeScene(8);
  FusionOptions fixed;
  fixed.adaptive_min_num_pixels = false;
  const std::vector<FusedPoint> strict = FuseDepthMaps(scene.views, LoaderFor(scene), fixed).ToPoints();
  const std::vector<FusedPoint> points = FuseDepthMaps(scene.views, LoaderFor(scene), FusionOptions()).ToPoints();
  size_t two_view = 0, seen_by_more = 0;
  for (const FusedPoint& p : points) {
    EXPECT_LT(SurfaceDistance(p.xyz.cast<double>()), 0.02) << p.xyz.transpose();
    if (p.visibility.size() != 2) continue;
    ++two_view;
    if (ViewsThatSee(scene, p.xyz.cast<double>()) > 2) ++seen_by_more;
  }
  EXPECT_GT(points.size(), strict.size() + 100) << strict.size();
  EXPECT_GT(two_view, 100u);
  // Most of them are where no third view sees the surface; the others (15% here) lie by a silhouette, where a
  // third view's pixel holds the nearer surface at this coarse resolution (96 x 72).
  EXPECT_LT(seen_by_more, two_view / 4) << seen_by_more << " of " << two_view;
}

TEST(Fusion, MissingDepthInTheOtherViewsDoesNotLowerTheBar) {
  // Only views 0 and 1 keep their depth: where the others have none (a filter removed it), a point two views
  // agree on still needs min_num_pixels, as floating points on textureless background would otherwise pass.
  Scene scene = MakeScene(8);
  for (size_t v = 2; v < scene.maps.size(); ++v) std::fill(scene.maps[v].depth.data().begin(), scene.maps[v].depth.data().end(), 0.0f);
  FusionOptions two;
  two.min_num_pixels = 2;
  const size_t agreed_by_two = FuseDepthMaps(scene.views, LoaderFor(scene), two).size();
  const size_t kept = FuseDepthMaps(scene.views, LoaderFor(scene), FusionOptions()).size();
  ASSERT_GT(agreed_by_two, 1000u);
  EXPECT_LT(kept, agreed_by_two / 20) << kept << " of " << agreed_by_two;
}

TEST(Fusion, TwoConfidentViewsSuffice) {
  // As above, only views 0 and 1 keep their depth; both are confident (0.9) in the left half of their maps only.
  Scene scene = MakeScene(8);
  for (size_t v = 2; v < scene.maps.size(); ++v) std::fill(scene.maps[v].depth.data().begin(), scene.maps[v].depth.data().end(), 0.0f);
  FusionOptions two;
  two.min_num_pixels = 2;
  const size_t agreed_by_two = FuseDepthMaps(scene.views, LoaderFor(scene), two).size();
  FusionOptions options;
  options.two_view_min_confidence = 0.5f;
  // Without confidence maps no pixel is confident: the bar stays at min_num_pixels.
  const size_t without_maps = FuseDepthMaps(scene.views, LoaderFor(scene), FusionOptions()).size();
  EXPECT_EQ(FuseDepthMaps(scene.views, LoaderFor(scene), options).size(), without_maps);
  for (ViewMaps& maps : scene.maps) {
    maps.confidence.Resize(kWidth, kHeight, 0.1f);
    for (int r = 0; r < kHeight; ++r)
      for (int c = 0; c < kWidth / 2; ++c) maps.confidence.at(r, c) = 0.9f;
  }
  FusionStats stats;
  const std::vector<FusedPoint> points = FuseDepthMaps(scene.views, LoaderFor(scene), options, &stats).ToPoints();
  size_t two_view = 0;
  for (const FusedPoint& p : points) {
    EXPECT_LT(SurfaceDistance(p.xyz.cast<double>()), 0.02) << p.xyz.transpose();
    if (p.visibility.size() != 2) continue;
    ++two_view;
    // Both of its pixels are in the confident half of their view (a pixel of rounding at the border).
    for (uint32_t v : p.visibility) {
      const Eigen::Vector2i cr = ImagePointToMapPixel(scene.views[v].camera.project(scene.views[v].pose.apply(p.xyz.cast<double>())));
      EXPECT_LE(cr.x(), kWidth / 2) << "view " << v << " " << p.xyz.transpose();
    }
  }
  EXPECT_EQ(stats.num_two_view_points, two_view);
  EXPECT_GT(two_view, agreed_by_two / 5) << two_view << " of " << agreed_by_two;
  EXPECT_GT(points.size(), 10 * (without_maps + 1)) << without_maps;
  // The threshold is a lower bound on both pixels: above every confidence, nothing changes.
  options.two_view_min_confidence = 0.95f;
  EXPECT_EQ(FuseDepthMaps(scene.views, LoaderFor(scene), options).size(), without_maps);
  options.two_view_min_confidence = -1.0f;
  EXPECT_THROW(options.Check(), Error);
}

TEST(Fusion, WrongRegionSeenByOneViewDoesNotAppear) {
  Scene scene = MakeScene(8);
  ViewMaps& maps = scene.maps[0];
  const View& view = scene.views[0];
  std::vector<Eigen::Vector3d> wrong;
  for (int r = 20; r < 50; ++r)
    for (int c = 30; c < 66; ++c) {
      if (!maps.depth.IsValid(r, c)) continue;
      maps.depth.at(r, c) *= 0.85f;
      wrong.push_back(view.pose.inverse().apply(view.camera.unproject(MapPixelToImagePoint(r, c), maps.depth.at(r, c))));
    }
  ASSERT_GT(wrong.size(), 500u);
  const std::vector<FusedPoint> points = FuseDepthMaps(scene.views, LoaderFor(scene), FusionOptions()).ToPoints();
  size_t near_wrong = 0;
  for (const FusedPoint& p : points) {
    if (SurfaceDistance(p.xyz.cast<double>()) < 0.02) continue;
    ++near_wrong;
  }
  EXPECT_EQ(near_wrong, 0u);
  for (const FusedPoint& p : points) {
    for (const Eigen::Vector3d& X : wrong) ASSERT_GT((p.xyz.cast<double>() - X).norm(), 0.01);
  }
}

TEST(Fusion, FlatClippedImageRegionsAreNotFused) {
  // In every view, the ground at x > 1 is painted flat near-black (a backdrop without texture: its depth would
  // be a guess), the ground at x < -1 dark but textured (a shadow with detail, kept).
  Scene scene = MakeScene(8);
  for (size_t v = 0; v < scene.views.size(); ++v) {
    const View& view = scene.views[v];
    ViewMaps& maps = scene.maps[v];
    for (int r = 0; r < kHeight; ++r)
      for (int c = 0; c < kWidth; ++c) {
        if (!maps.depth.IsValid(r, c)) continue;
        const Eigen::Vector3d X =
            view.pose.inverse().apply(view.camera.unproject(MapPixelToImagePoint(r, c), maps.depth.at(r, c)));
        if (std::abs(X.z() - kGround) > 1e-6) continue;
        const uint8_t value = X.x() > 1 ? 3 : X.x() < -1 ? static_cast<uint8_t>(((r / 2 + c / 2) % 2) ? 20 : 4) : 0;
        if (value == 0) continue;
        for (int ch = 0; ch < 3; ++ch) maps.image.at(r, c, ch) = value;
      }
  }
  // Away from the borders of the painted regions, where a pixel's 5 x 5 window (up to a few footprints on the
  // ground at these grazing angles) reaches the texture next to them.
  auto count = [](const std::vector<FusedPoint>& points, bool flat_side) {
    size_t n = 0;
    for (const FusedPoint& p : points) {
      const bool ground = std::abs(p.xyz.z() - kGround) < 0.02;
      n += ground && (flat_side ? p.xyz.x() > 1.5 : p.xyz.x() < -1.5) ? 1 : 0;
    }
    return n;
  };
  const std::vector<FusedPoint> points = FuseDepthMaps(scene.views, LoaderFor(scene), FusionOptions()).ToPoints();
  FusionOptions off;
  off.skip_clipped_margin = 0;
  const std::vector<FusedPoint> unfiltered = FuseDepthMaps(scene.views, LoaderFor(scene), off).ToPoints();
  ASSERT_GT(count(unfiltered, true), 100u);
  EXPECT_EQ(count(points, true), 0u);
  EXPECT_GT(count(points, false), count(unfiltered, false) * 9 / 10);
}

TEST(Fusion, DeterministicAcrossThreadCountsAndCacheSizes) {
  const Scene scene = MakeScene(6);
  FusionOptions one;
  one.num_threads = 1;
  FusionOptions many;
  many.num_threads = 3;
  many.rows_per_block = 7;
  many.cache_size = 2;
  FusionStats stats;
  const PointCloud a = FuseDepthMaps(scene.views, LoaderFor(scene), one);
  const PointCloud b = FuseDepthMaps(scene.views, LoaderFor(scene), many, &stats);
  ASSERT_GT(a.size(), 1000u);
  a.CheckConsistent();
  b.CheckConsistent();
  EXPECT_EQ(a.xyz, b.xyz);
  EXPECT_EQ(a.normal, b.normal);
  EXPECT_EQ(a.rgb, b.rgb);
  EXPECT_EQ(a.visibility, b.visibility);
  EXPECT_EQ(a.visibility_offsets, b.visibility_offsets);
  // Every view needs all 6 at once here (empty neighbour lists = all views), so the cache holds 6.
  EXPECT_EQ(stats.max_cached_views, 6u);
}

TEST(Fusion, NeighbourhoodsBoundTheMemory) {
  Scene scene = MakeScene(12);
  for (int v = 0; v < 12; ++v) scene.views[v].neighbors = {(v + 1) % 12, (v + 11) % 12, (v + 2) % 12};
  FusionStats stats;
  const auto points = FuseDepthMaps(scene.views, LoaderFor(scene), FusionOptions(), &stats).ToPoints();
  EXPECT_GT(points.size(), 1000u);
  EXPECT_LE(stats.max_cached_views, 4u);
  EXPECT_GT(stats.num_map_loads, 12u);
  for (const FusedPoint& p : points) {
    EXPECT_LT(SurfaceDistance(p.xyz.cast<double>()), 0.01);
  }
}

TEST(Fusion, MasksConfidenceAndBoundingBox) {
  Scene scene = MakeScene(8);
  const auto all = FuseDepthMaps(scene.views, LoaderFor(scene), FusionOptions()).ToPoints();
  // Only the sphere's top half: z > 0.
  FusionOptions boxed;
  boxed.bounding_box = Eigen::AlignedBox3d(Eigen::Vector3d(-2, -2, 0), Eigen::Vector3d(2, 2, 2));
  const auto top = FuseDepthMaps(scene.views, LoaderFor(scene), boxed).ToPoints();
  ASSERT_GT(top.size(), 100u);
  EXPECT_LT(top.size(), all.size());
  for (const FusedPoint& p : top) EXPECT_GT(p.xyz.z(), 0);
  // Masks that exclude everything: nothing fuses. A mask at another size than the map is sampled.
  for (ViewMaps& maps : scene.maps) maps.mask.Resize(2 * kWidth, 2 * kHeight, 0);
  EXPECT_TRUE(FuseDepthMaps(scene.views, LoaderFor(scene), FusionOptions()).empty());
  // Confidence below the threshold everywhere but in the top rows.
  for (ViewMaps& maps : scene.maps) {
    maps.mask = Mask();
    maps.confidence.Resize(kWidth, kHeight, 0.1f);
    for (int c = 0; c < kWidth; ++c)
      for (int r = 0; r < 36; ++r) maps.confidence.at(r, c) = 0.9f;
  }
  FusionOptions confident;
  confident.min_confidence = 0.5f;
  const auto some = FuseDepthMaps(scene.views, LoaderFor(scene), confident).ToPoints();
  EXPECT_GT(some.size(), 0u);
  EXPECT_LT(some.size(), all.size());
}

TEST(Fusion, BadInputIsAClearError) {
  Scene scene = MakeScene(3);
  FusionOptions bad;
  bad.max_depth_error = 0;
  EXPECT_THROW(FuseDepthMaps(scene.views, LoaderFor(scene), bad), Error);
  scene.maps[1].normals.Resize(10, 10);
  try {
    FuseDepthMaps(scene.views, LoaderFor(scene), FusionOptions());
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("view1.png': the normal map is 10x10 but the depth map is 96x72"),
              std::string::npos)
        << e.what();
  }
  scene = MakeScene(3);
  FusionOptions confident;
  confident.min_confidence = 0.5f;
  EXPECT_THROW(FuseDepthMaps(scene.views, LoaderFor(scene), confident), Error);
  scene.views[0].neighbors = {1, 1};
  EXPECT_THROW(FuseDepthMaps(scene.views, LoaderFor(scene), FusionOptions()), Error);
}

}  // namespace
}  // namespace fusion
}  // namespace mvs2
