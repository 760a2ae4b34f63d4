#include "pipelines/synth/render.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <sstream>

#include "core/depth_geometry.h"
#include "core/error.h"
#include "core/progress.h"
#include "core/thread_pool.h"
#include "pipelines/synth/camera_path.h"

namespace mvs2 {
namespace synth {

namespace {

constexpr double kPi = 3.14159265358979323846;

double Seconds(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

Eigen::Vector3d Sky(const Eigen::Vector3d& dir) {
  const double t = std::clamp(dir.z(), 0.0, 1.0);
  return (1 - t) * Eigen::Vector3d(0.75, 0.8, 0.88) + t * Eigen::Vector3d(0.3, 0.45, 0.8);
}

// Standard normal from two hashed uniforms (Box-Muller).
double HashGaussian(uint64_t h) {
  const double u1 = std::max(HashToUnit(h), 1e-300);
  const double u2 = HashToUnit(HashCombine(h, 0x9E37));
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2 * kPi * u2);
}

struct Candidate {
  Eigen::Vector3d xyz;
  Eigen::Vector3d normal;
};

// Uniform surface samples: `count` expected in the region of interest (roi_only) or over all surfaces.
std::vector<Candidate> SampleSurfaces(const Scene& scene, int count, bool roi_only, uint64_t seed,
                                      double* spacing = nullptr) {
  std::vector<double> fraction(scene.size(), 1.0);
  double area = 0;
  for (size_t i = 0; i < scene.size(); ++i) {
    const SceneObject& object = scene.object(i);
    if (roi_only) {
      if (scene.roi.contains(object.bounds)) {
        fraction[i] = 1.0;
      } else if (scene.roi.intersection(object.bounds).isEmpty()) {
        fraction[i] = 0.0;
      } else {
        std::mt19937_64 rng(HashCombine(seed, 7000 + i));
        int inside = 0;
        const int trials = 8192;
        Eigen::Vector3d p, n;
        for (int k = 0; k < trials; ++k) {
          object.shape->Sample(rng, &p, &n);
          inside += scene.roi.contains(p) ? 1 : 0;
        }
        fraction[i] = static_cast<double>(inside) / trials;
      }
    }
    area += fraction[i] * object.shape->Area();
  }
  std::vector<Candidate> candidates;
  if (area <= 0 || count <= 0) return candidates;
  if (spacing != nullptr) *spacing = std::sqrt(area / count);
  const double density = count / area;
  for (size_t i = 0; i < scene.size(); ++i) {
    if (fraction[i] <= 0) continue;
    const SceneObject& object = scene.object(i);
    std::mt19937_64 rng(HashCombine(seed, 8000 + i));
    const long long draws = std::llround(density * object.shape->Area());
    Candidate c;
    for (long long k = 0; k < draws; ++k) {
      object.shape->Sample(rng, &c.xyz, &c.normal);
      if (roi_only && !scene.roi.contains(c.xyz)) continue;
      candidates.push_back(c);
    }
  }
  return candidates;
}

uint8_t ToByte(double v) { return static_cast<uint8_t>(std::clamp(std::lround(v), 0L, 255L)); }

Eigen::Matrix<uint8_t, 3, 1> ToRgb8(const Eigen::Vector3d& linear) {
  return Eigen::Matrix<uint8_t, 3, 1>(ToByte(255 * LinearToSrgb(linear.x())), ToByte(255 * LinearToSrgb(linear.y())),
                                      ToByte(255 * LinearToSrgb(linear.z())));
}

// Keeps the candidates seen by at least two views, with their tracks, normals facing the viewers and colours.
std::vector<SurfacePoint> ObservePoints(const Scene& scene, const std::vector<View>& views,
                                        const std::vector<Candidate>& candidates, ThreadPool& pool) {
  std::vector<SurfacePoint> observed(candidates.size());
  const size_t chunk = 2048;
  const size_t num_chunks = (candidates.size() + chunk - 1) / chunk;
  pool.ParallelFor(num_chunks, [&](size_t c, int) {
    for (size_t k = c * chunk; k < std::min(candidates.size(), (c + 1) * chunk); ++k) {
      SurfacePoint& point = observed[k];
      point.xyz = candidates[k].xyz;
      point.normal = candidates[k].normal;
      for (size_t v = 0; v < views.size(); ++v) {
        Eigen::Vector2d pixel;
        if (PointVisible(scene, views[v], point.xyz, point.normal, &pixel)) {
          point.views.push_back(static_cast<uint32_t>(v));
          point.pixels.push_back(pixel);
        }
      }
      if (point.views.size() < 2) continue;
      const Eigen::Vector3d center = views[point.views[0]].pose.center();
      if (point.normal.dot(center - point.xyz) < 0) point.normal = -point.normal;
      // The colour as the first view sees it (the hit carries the texture coordinates a sample lacks).
      Ray ray;
      ray.origin = center;
      ray.dir = (point.xyz - center).normalized();
      SurfaceHit hit;
      if (scene.Intersect(ray, 0, 1e30, &hit)) point.rgb = ToRgb8(scene.Shade(hit, true));
    }
  });
  std::vector<SurfacePoint> kept;
  for (SurfacePoint& point : observed) {
    if (point.views.size() >= 2) kept.push_back(std::move(point));
  }
  return kept;
}

}  // namespace

void SynthOptions::Check() const {
  MVS2_CHECK(std::find(SceneKinds().begin(), SceneKinds().end(), scene) != SceneKinds().end(),
             "synth: unknown scene '" << scene << "' (objects, blocks, terrain, mesh)");
  MVS2_CHECK(scene != "mesh" || !mesh_path.empty(), "synth: scene 'mesh' needs mesh_path (--mesh)");
  MVS2_CHECK(std::find(CameraPathKinds().begin(), CameraPathKinds().end(), path) != CameraPathKinds().end(),
             "synth: unknown camera path '" << path << "' (ring, hemisphere, forward, street)");
  MVS2_CHECK(num_views >= 2 && num_views <= 9999, "synth: num_views must be in [2, 9999], got " << num_views);
  MVS2_CHECK(width >= 16 && height >= 16 && width <= 16384 && height <= 16384,
             "synth: image size must be in [16, 16384], got " << width << "x" << height);
  MVS2_CHECK(fov_deg > 5 && fov_deg < 150, "synth: fov_deg must be in (5, 150), got " << fov_deg);
  MVS2_CHECK(distance_factor == 0 || distance_factor > 1.2,
             "synth: distance_factor must be 0 (automatic) or above 1.2, got " << distance_factor);
  MVS2_CHECK(elevation_deg >= 5 && elevation_deg <= 80, "synth: elevation_deg must be in [5, 80], got " << elevation_deg);
  MVS2_CHECK(supersample >= 1 && supersample <= 8, "synth: supersample must be in [1, 8], got " << supersample);
  MVS2_CHECK(brightness_jitter >= 0 && brightness_jitter < 1, "synth: brightness_jitter must be in [0, 1), got " << brightness_jitter);
  MVS2_CHECK(noise_sigma >= 0 && noise_sigma <= 100, "synth: noise_sigma must be in [0, 100], got " << noise_sigma);
  MVS2_CHECK(num_sparse_points >= 0, "synth: num_sparse_points must not be negative, got " << num_sparse_points);
  MVS2_CHECK(num_gt_points >= 0, "synth: num_gt_points must not be negative, got " << num_gt_points);
  MVS2_CHECK(occlusion_neighbors >= 0, "synth: occlusion_neighbors must not be negative, got " << occlusion_neighbors);
  MVS2_CHECK(num_threads >= -1, "synth: num_threads must be -1 (all cores) or positive, got " << num_threads);
}

Ray PixelRay(const View& view, const Eigen::Vector2d& pixel) {
  const Eigen::Matrix3d R = view.pose.R();
  Ray ray;
  ray.origin = view.pose.center();
  ray.dir = (R.transpose() * view.camera.ray(pixel)).normalized();
  return ray;
}

bool PointVisible(const Scene& scene, const View& view, const Eigen::Vector3d& X, const Eigen::Vector3d& n,
                  Eigen::Vector2d* pixel) {
  (void)n;  // orientation of sampled normals is not reliable for meshes; the occlusion ray decides
  const Eigen::Vector3d Xc = view.pose.apply(X);
  if (Xc.z() <= 1e-9) return false;
  *pixel = view.camera.project(Xc);
  if (!view.camera.InImage(*pixel)) return false;
  const Eigen::Vector3d C = view.pose.center();
  const double dist = (X - C).norm();
  Ray ray;
  ray.origin = C;
  ray.dir = (X - C) / dist;
  // A surface closer than the point by more than a tiny relative tolerance hides it.
  return !scene.Occluded(ray, 0.0, dist * (1.0 - 1e-5));
}

std::vector<int> NearestViews(const std::vector<View>& views, int i, int count) {
  std::vector<std::pair<double, int>> order;
  const Eigen::Vector3d center = views[i].pose.center();
  for (int j = 0; j < static_cast<int>(views.size()); ++j) {
    if (j != i) order.emplace_back((views[j].pose.center() - center).norm(), j);
  }
  std::sort(order.begin(), order.end());
  std::vector<int> nearest;
  for (int k = 0; k < std::min(count, static_cast<int>(order.size())); ++k) nearest.push_back(order[k].second);
  return nearest;
}

SynthSetup MakeSetup(const SynthOptions& options) {
  options.Check();
  SceneSpec spec;
  spec.kind = options.scene;
  spec.seed = options.seed;
  spec.mesh_path = options.mesh_path;
  spec.texture_path = options.texture_path;
  auto scene = std::make_shared<Scene>(BuildScene(spec));

  const double fx = options.width / (2.0 * std::tan(options.fov_deg * kPi / 360.0));
  const Camera camera = Camera::Pinhole(options.width, options.height, fx, fx, options.width / 2.0, options.height / 2.0);
  const double half_fov_min = std::atan(0.5 * std::min(options.width, options.height) / fx);
  CameraPathSpec path;
  path.kind = options.path;
  path.num_views = options.num_views;
  path.target = scene->target;
  path.elevation_deg = options.elevation_deg;
  path.distance = options.distance_factor > 0 ? options.distance_factor * scene->object_radius
                                              : scene->object_radius / std::sin(half_fov_min);
  const std::vector<Pose> poses = MakeCameraPath(path);

  if (options.path == "street") {
    // The first group framed as one scene would be, repeated along the line of cameras (SceneSpec).
    spec.street_length = path.StreetLength();
    spec.street_camera_distance = path.distance * std::cos(path.elevation_deg * kPi / 180.0);
  } else {
    // The backdrop just beyond the farthest camera: every view sees it behind the objects, and the depth range
    // (which the backdrop bounds) stays as tight as the cameras allow.
    double farthest = 0;
    for (const Pose& pose : poses) farthest = std::max(farthest, pose.center().head<2>().norm());
    spec.backdrop_radius = std::max(1.3 * farthest, 2.0 * scene->object_radius);
  }
  scene = std::make_shared<Scene>(BuildScene(spec));

  SynthSetup setup;
  setup.scene = scene;
  for (size_t i = 0; i < poses.size(); ++i) {
    View view;
    char name[32];
    std::snprintf(name, sizeof(name), "%04zu.png", i + 1);
    view.name = name;
    view.camera = camera;
    view.pose = poses[i];
    setup.views.push_back(view);
  }
  return setup;
}

SynthResult RenderScene(const SynthOptions& options) {
  const auto start = std::chrono::steady_clock::now();
  SynthSetup setup = MakeSetup(options);
  const Scene& scene = *setup.scene;
  SynthResult result;
  result.options = options;
  result.scene = setup.scene;
  ThreadPool pool(options.num_threads);

  std::ostringstream quiet;
  ProgressOptions progress_options;
  if (!options.verbose) progress_options.stream = &quiet;

  const int W = options.width, H = options.height, ss = options.supersample;
  Progress progress("render", setup.views.size(), progress_options);
  for (size_t v = 0; v < setup.views.size(); ++v) {
    RenderedView out;
    out.view = setup.views[v];
    out.gain = 1.0 + options.brightness_jitter * (2.0 * HashToUnit(HashCombine(options.seed, 0xB1000 + v)) - 1.0);
    out.rgb.assign(static_cast<size_t>(W) * H * 3, 0);
    out.depth.Resize(W, H);
    out.normal.Resize(W, H);
    const View& view = out.view;
    const Eigen::Matrix3d R = view.pose.R();
    const Eigen::Vector3d C = view.pose.center();
    std::vector<int> object_pixels(H, 0);
    pool.ParallelFor(H, [&](size_t row_index, int) {
      const int row = static_cast<int>(row_index);
      for (int col = 0; col < W; ++col) {
        Eigen::Vector3d sum = Eigen::Vector3d::Zero();
        for (int sy = 0; sy < ss; ++sy) {
          for (int sx = 0; sx < ss; ++sx) {
            const Ray ray = PixelRay(view, Eigen::Vector2d(col + (sx + 0.5) / ss, row + (sy + 0.5) / ss));
            SurfaceHit hit;
            const bool found = scene.Intersect(ray, 0.0, 1e30, &hit);
            sum += found ? scene.Shade(hit, options.shadows) : Sky(ray.dir);
          }
        }
        // Ground truth at the point the map pixel samples (COLMAP's dense convention, core/depth_geometry.h).
        SurfaceHit center_hit;
        const bool center_found = scene.Intersect(PixelRay(view, MapPixelToImagePoint(row, col)), 0.0, 1e30, &center_hit);
        if (center_found) {
          const Eigen::Vector3d Xc = R * (center_hit.point - C);
          out.depth.at(row, col) = static_cast<float>(Xc.z());
          out.normal.set_normal(row, col, (R * center_hit.normal).cast<float>());
          if (scene.object(center_hit.shape).role == SurfaceRole::kObject) ++object_pixels[row];
        }
        const Eigen::Vector3d linear = sum / (ss * ss) * out.gain;
        const size_t pixel_index = static_cast<size_t>(row) * W + col;
        for (int ch = 0; ch < 3; ++ch) {
          double value = 255.0 * LinearToSrgb(linear[ch]);
          if (options.noise_sigma > 0) {
            const uint64_t h = HashCombine(HashCombine(HashCombine(options.seed, 0x4015E + v), pixel_index), ch);
            value += options.noise_sigma * HashGaussian(h);
          }
          out.rgb[pixel_index * 3 + ch] = ToByte(value);
        }
      }
    });
    long long objects = 0;
    for (int count : object_pixels) objects += count;
    out.object_fraction = static_cast<double>(objects) / (static_cast<double>(W) * H);
    MVS2_CHECK(out.object_fraction >= 0.01, "synth: view " << view.name << " of scene '" << options.scene << "' ("
                                                           << options.path << " path) sees the objects in only "
                                                           << 100 * out.object_fraction << "% of its pixels");
    result.views.push_back(std::move(out));
    progress.Step(view.name);
  }
  progress.Finish();
  result.render_seconds = Seconds(start);

  // Sparse points: half in the evaluation region, half over everything, so depth ranges cover the backdrop.
  std::vector<Candidate> sparse = SampleSurfaces(scene, options.num_sparse_points / 2, true, HashCombine(options.seed, 0x5A));
  const std::vector<Candidate> sparse_all =
      SampleSurfaces(scene, options.num_sparse_points - options.num_sparse_points / 2, false, HashCombine(options.seed, 0x5B));
  sparse.insert(sparse.end(), sparse_all.begin(), sparse_all.end());
  result.sparse_points = ObservePoints(scene, setup.views, sparse, pool);
  result.gt_points = ObservePoints(
      scene, setup.views,
      SampleSurfaces(scene, options.num_gt_points, true, HashCombine(options.seed, 0x6A), &result.gt_point_spacing), pool);

  // Occlusion masks: each view against its nearest views.
  for (int i = 0; i < static_cast<int>(setup.views.size()); ++i) {
    for (const int j : NearestViews(setup.views, i, options.occlusion_neighbors)) {
      OcclusionMask occlusion;
      occlusion.ref = i;
      occlusion.src = j;
      occlusion.mask.assign(static_cast<size_t>(W) * H, kOccBackground);
      const View& ref = setup.views[i];
      const View& src = setup.views[j];
      pool.ParallelFor(H, [&](size_t row, int) {
        for (int col = 0; col < W; ++col) {
          SurfaceHit hit;
          if (!scene.Intersect(PixelRay(ref, MapPixelToImagePoint(row, col)), 0.0, 1e30, &hit)) continue;
          uint8_t code = kOccOutside;
          const Eigen::Vector3d Xc = src.pose.apply(hit.point);
          if (Xc.z() > 1e-9 && src.camera.InImage(src.camera.project(Xc))) {
            Eigen::Vector2d pixel;
            code = PointVisible(scene, src, hit.point, hit.normal, &pixel) ? kOccVisible : kOccHidden;
          }
          occlusion.mask[row * W + col] = code;
        }
      });
      result.occlusions.push_back(std::move(occlusion));
    }
  }
  result.total_seconds = Seconds(start);
  return result;
}

}  // namespace synth
}  // namespace mvs2
