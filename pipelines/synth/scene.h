// The synthetic scenes: shapes with their materials, the light, and the region that holds the objects.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "pipelines/synth/geometry.h"
#include "pipelines/synth/texture.h"

namespace mvs2 {
namespace synth {

struct Material {
  SolidTexture solid;                          // used when `image` is null
  std::shared_ptr<const ImageTexture> image;   // addressed by the hit's uv (meshes with texture coordinates)
};

enum class SurfaceRole { kObject, kGround, kBackdrop };
const char* SurfaceRoleName(SurfaceRole role);

struct SceneObject {
  std::unique_ptr<Shape> shape;
  Material material;
  SurfaceRole role = SurfaceRole::kObject;
  Eigen::AlignedBox3d bounds;  // cached shape->Bounds()
  Eigen::AlignedBox3d padded;  // bounds grown by a hair, so the slab test never misses flat shapes
};

class Scene {
 public:
  Scene() = default;
  Scene(Scene&&) = default;
  Scene& operator=(Scene&&) = default;

  void Add(std::unique_ptr<Shape> shape, Material material, SurfaceRole role);

  // The nearest hit in (t_min, t_max) over all shapes; hit->shape is set.
  bool Intersect(const Ray& ray, double t_min, double t_max, SurfaceHit* hit) const;
  // True when any shape is hit in (t_min, t_max).
  bool Occluded(const Ray& ray, double t_min, double t_max) const;
  // The same nearest hit, testing every shape without the bounding-box culling (tests compare the two).
  bool IntersectBruteForce(const Ray& ray, double t_min, double t_max, SurfaceHit* hit) const;

  // Linear RGB albedo at a hit.
  Eigen::Vector3d Albedo(const SurfaceHit& hit) const;
  // Lambertian radiance (linear RGB) at a surface point with this shading normal, with the fixed light and,
  // when `shadows`, a shadow ray towards it.
  Eigen::Vector3d Shade(const SurfaceHit& hit, bool shadows) const;

  size_t size() const { return objects_.size(); }
  const SceneObject& object(size_t i) const { return objects_[i]; }

  // Name of the scene kind ("objects", ...).
  std::string name;
  // Unit vector towards the (directional) light, and the ambient and diffuse weights.
  Eigen::Vector3d light_dir = Eigen::Vector3d(0.35, -0.45, 0.82).normalized();
  double ambient = 0.35;
  double diffuse = 0.75;
  // Where the cameras look, and the box holding the objects plus a margin of ground: the evaluation region.
  Eigen::Vector3d target = Eigen::Vector3d::Zero();
  Eigen::AlignedBox3d roi;
  // Radius of a sphere around `target` that holds every object; cameras frame it.
  double object_radius = 1.0;
  // Every surface, ground and backdrop included.
  Eigen::AlignedBox3d Bounds() const;

 private:
  std::vector<SceneObject> objects_;
};

// The scene kinds: "objects" (the demo: box, sphere, cylinder, bumpy height field, small box), "blocks" (a grid
// of boxes of varied heights and a sphere, many depth discontinuities), "terrain" (a large height field with a
// cylinder and a sphere) and "mesh" (an OBJ with a texture image). All stand on a textured ground disc inside
// a textured cylindrical backdrop. `seed` draws the textures and the random layout details.
struct SceneSpec {
  std::string kind = "objects";
  uint64_t seed = 1;
  std::string mesh_path;     // for "mesh": the OBJ file
  std::string texture_path;  // for "mesh": its texture image; empty = a solid texture
  // Radius of the backdrop wall; 0 = automatic (so it lies beyond the cameras).
  double backdrop_radius = 0.0;
  // A street (the "street" camera path) when positive: the kind's objects, as one group, repeated along +X (each
  // copy with its own seed) far enough past both ends of a line of cameras this long, centred on the first
  // group, on a long ground strip in front of a facade wall behind the objects instead of the disc and the
  // cylindrical backdrop. `target` and `object_radius` stay those of the first group, `roi` covers them all.
  double street_length = 0.0;
  // For a street: how far in front of the objects' centre line (along -Y) the cameras stand; the ground strip
  // reaches past them.
  double street_camera_distance = 0.0;
};
const std::vector<std::string>& SceneKinds();
Scene BuildScene(const SceneSpec& spec);

}  // namespace synth
}  // namespace mvs2
