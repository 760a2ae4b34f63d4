// `mvs2 synth`: renders a synthetic scene with exact ground truth (images, cameras, sparse points, depth,
// normals, dense surface samples, occlusion masks). A deterministic CPU ray caster: the same options give the
// same bytes whatever the number of threads, because every pixel and every sample draws its random numbers
// from a hash of (seed, view, pixel), never from a shared generator.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "core/map.h"
#include "core/view.h"
#include "pipelines/synth/scene.h"

namespace mvs2 {
namespace synth {

struct SynthOptions {
  // Scene kind: objects (the demo), blocks, terrain or mesh (see SceneKinds()).
  std::string scene = "objects";
  // For the mesh scene: the OBJ file and its texture image (texture optional: a solid texture otherwise).
  std::string mesh_path;
  std::string texture_path;
  // Camera path: ring, hemisphere, forward or street (a line of cameras looking sideways at the scene's objects
  // repeated along it: CameraPathSpec, SceneSpec::street_length; the camera step is fixed, so more views make a
  // longer street).
  std::string path = "ring";
  int num_views = 16;
  int width = 640;
  int height = 480;
  // Horizontal field of view in degrees; square pixels, principal point at the image centre.
  double fov_deg = 55.0;
  // Camera distance from the target as a multiple of the objects' bounding radius; 0 = frame the objects.
  double distance_factor = 0.0;
  // Elevation of the ring, the forward path and the street, degrees.
  double elevation_deg = 25.0;
  // Draws the textures, the layout details, the per-view brightness and the image noise.
  uint64_t seed = 1;
  // Supersampling: supersample x supersample rays per pixel, box filtered (anti-aliasing).
  int supersample = 3;
  // Cast shadow rays towards the light.
  bool shadows = true;
  // Per-view brightness gain drawn uniformly from [1 - jitter, 1 + jitter]; 0 = every view the same.
  double brightness_jitter = 0.0;
  // Standard deviation of Gaussian image noise, in 8-bit grey levels; 0 = none.
  double noise_sigma = 0.0;
  // Candidate surface points for the sparse model; those seen by at least two views are kept. Half are drawn
  // in the evaluation region, half over every surface (ground and backdrop too), so depth ranges cover all.
  int num_sparse_points = 4000;
  // Candidate dense surface samples in the evaluation region (gt/points.ply); those seen by >= 2 views kept.
  // A million gives a spacing of about 0.1% of the region's diagonal in the default scene.
  int num_gt_points = 1000000;
  // Occlusion masks for each view against its this many nearest views (by camera centre; at most all others).
  int occlusion_neighbors = 2;
  // -1 = all cores.
  int num_threads = -1;
  // Print per-view progress.
  bool verbose = true;

  void Check() const;
};

// One rendered view. rgb is 8-bit, row-major, 3 channels in R, G, B order.
struct RenderedView {
  View view;  // name "0001.png", ..., PINHOLE camera, exact pose
  std::vector<uint8_t> rgb;
  DepthMap depth;    // z-depth at each map pixel's sample point (core/depth_geometry.h), 0 = sky
  NormalMap normal;  // exact geometric normal, camera frame, facing the camera, 0 = background
  double gain = 1.0;          // the brightness gain applied to this view
  double object_fraction = 0.0;  // fraction of pixels that see an object (not ground, backdrop or sky)
};

// A surface point with the views that see it (indices into SynthResult::views) and its pixel in each.
struct SurfacePoint {
  Eigen::Vector3d xyz = Eigen::Vector3d::Zero();
  Eigen::Vector3d normal = Eigen::Vector3d::Zero();  // world frame, outward
  Eigen::Matrix<uint8_t, 3, 1> rgb = Eigen::Matrix<uint8_t, 3, 1>::Zero();
  std::vector<uint32_t> views;
  std::vector<Eigen::Vector2d> pixels;
};

// For view `ref`, per pixel: kOccVisible where its surface point is seen by view `src`, kOccHidden where
// another surface hides it in `src`, kOccOutside where it projects outside `src`'s image (or behind it), and
// kOccBackground where `ref` sees no surface there.
constexpr uint8_t kOccVisible = 0;
constexpr uint8_t kOccBackground = 64;
constexpr uint8_t kOccOutside = 128;
constexpr uint8_t kOccHidden = 255;
struct OcclusionMask {
  int ref = 0;
  int src = 0;
  std::vector<uint8_t> mask;  // row-major, the size of ref's image
};

struct SynthResult {
  SynthOptions options;
  std::shared_ptr<const Scene> scene;
  std::vector<RenderedView> views;
  std::vector<SurfacePoint> sparse_points;
  std::vector<SurfacePoint> gt_points;
  std::vector<OcclusionMask> occlusions;
  // Mean spacing of the dense candidates, sqrt(area / count): distances below it are sampling, not error.
  double gt_point_spacing = 0.0;
  double render_seconds = 0.0;
  double total_seconds = 0.0;
};

// Builds the scene and cameras of the options and renders everything. Throws mvs2::Error on bad options or
// when a camera does not see the main object.
SynthResult RenderScene(const SynthOptions& options);

// The scene and cameras alone, without rendering (tests and tools that need the exact geometry).
struct SynthSetup {
  std::shared_ptr<const Scene> scene;
  std::vector<View> views;
};
SynthSetup MakeSetup(const SynthOptions& options);

// The ray through pixel coordinates (corner convention) of a view, in world coordinates, unit direction.
Ray PixelRay(const View& view, const Eigen::Vector2d& pixel);
// True when the surface point X (with outward normal n) is seen by the view: in front, inside the image, facing
// it and not hidden by another surface. Sets *pixel to its projection.
bool PointVisible(const Scene& scene, const View& view, const Eigen::Vector3d& X, const Eigen::Vector3d& n,
                  Eigen::Vector2d* pixel);

// The indices of the `count` views nearest to view i by camera centre (ties by index).
std::vector<int> NearestViews(const std::vector<View>& views, int i, int count);

}  // namespace synth
}  // namespace mvs2
