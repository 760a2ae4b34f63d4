#include "pipelines/synth/scene.h"

#include <algorithm>
#include <cmath>

#include "core/error.h"

namespace mvs2 {
namespace synth {

namespace {

constexpr double kPi = 3.14159265358979323846;

Material Solid(uint64_t seed, double cell_size, const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  SolidTextureParams params;
  params.seed = seed;
  params.cell_size = cell_size;
  params.color_a = a;
  params.color_b = b;
  Material material;
  material.solid = SolidTexture(params);
  return material;
}

// Random colour with some saturation, from the scene seed and a slot.
Eigen::Vector3d Color(uint64_t seed, int slot) {
  Eigen::Vector3d c;
  for (int k = 0; k < 3; ++k) c[k] = 0.1 + 0.8 * HashToUnit(HashCombine(seed, 1000 + 3 * slot + k));
  return c;
}

// The kind's group of objects, shifted by `o` (the street's copies; zero for the single group).
void AddObjects(const SceneSpec& spec, uint64_t seed, const Eigen::Vector3d& o, Scene* scene) {
  std::mt19937_64 rng(HashCombine(seed, 77));
  auto object_material = [&](int slot, double cell) {
    return Solid(HashCombine(seed, 500 + slot), cell, Color(seed, 2 * slot), Color(seed, 2 * slot + 1));
  };
  if (spec.kind == "objects") {
    scene->Add(std::make_unique<Box>(o + Eigen::Vector3d(0.85, 0.25, 0.5), Eigen::Vector3d(0.45, 0.35, 0.5), 0.45),
               object_material(0, 0.18), SurfaceRole::kObject);
    scene->Add(std::make_unique<Sphere>(o + Eigen::Vector3d(-0.55, 0.65, 0.55), 0.55), object_material(1, 0.16),
               SurfaceRole::kObject);
    scene->Add(std::make_unique<Cylinder>(o + Eigen::Vector3d(0.15, -0.75, 0.0), 0.3, 1.3), object_material(2, 0.14),
               SurfaceRole::kObject);
    scene->Add(MakeHeightField(o + Eigen::Vector3d(-0.85, -0.55, 0.0), 1.1, 0.45, 48, HashCombine(seed, 3)),
               object_material(3, 0.15), SurfaceRole::kObject);
    scene->Add(std::make_unique<Box>(o + Eigen::Vector3d(0.2, 1.25, 0.2), Eigen::Vector3d(0.22, 0.22, 0.2), -0.3),
               object_material(4, 0.12), SurfaceRole::kObject);
  } else if (spec.kind == "blocks") {
    int slot = 0;
    for (int j = -1; j <= 1; ++j) {
      for (int i = -1; i <= 1; ++i) {
        const double h = 0.25 + 1.1 * UniformUnit(rng);
        const Eigen::Vector3d center(0.85 * i + 0.15 * (UniformUnit(rng) - 0.5), 0.85 * j + 0.15 * (UniformUnit(rng) - 0.5), h / 2);
        const Eigen::Vector3d half(0.22 + 0.08 * UniformUnit(rng), 0.22 + 0.08 * UniformUnit(rng), h / 2);
        scene->Add(std::make_unique<Box>(o + center, half, 0.6 * (UniformUnit(rng) - 0.5)), object_material(slot, 0.14),
                   SurfaceRole::kObject);
        ++slot;
      }
    }
    scene->Add(std::make_unique<Sphere>(o + Eigen::Vector3d(0.42, -0.42, 1.55), 0.3), object_material(slot, 0.1),
               SurfaceRole::kObject);
  } else if (spec.kind == "terrain") {
    scene->Add(MakeHeightField(o, 2.8, 0.8, 96, HashCombine(seed, 5)), object_material(0, 0.2),
               SurfaceRole::kObject);
    scene->Add(std::make_unique<Cylinder>(o + Eigen::Vector3d(0.9, 0.8, 0.0), 0.22, 1.4), object_material(1, 0.12),
               SurfaceRole::kObject);
    scene->Add(std::make_unique<Sphere>(o + Eigen::Vector3d(-0.8, 0.7, 0.9), 0.35), object_material(2, 0.12),
               SurfaceRole::kObject);
  } else if (spec.kind == "mesh") {
    MVS2_CHECK(!spec.mesh_path.empty(), "scene 'mesh' needs a mesh file (--mesh PATH.obj)");
    ObjMesh obj = ReadObj(spec.mesh_path);
    // OBJ files are Y-up by convention; the scenes are Z-up. Scale the largest extent to 2 units, stand it
    // on the ground, centred on the vertical axis.
    Eigen::AlignedBox3d box;
    for (Eigen::Vector3d& v : obj.vertices) {
      v = Eigen::Vector3d(v.x(), -v.z(), v.y());
      box.extend(v);
    }
    const double extent = box.sizes().maxCoeff();
    MVS2_CHECK(extent > 0, spec.mesh_path << ": mesh has zero extent");
    const double scale = 2.0 / extent;
    const Eigen::Vector3d offset(-box.center().x(), -box.center().y(), -box.min().z());
    for (Eigen::Vector3d& v : obj.vertices) v = (v + offset) * scale + o;
    Material material = object_material(0, 0.15);
    if (!spec.texture_path.empty()) {
      MVS2_CHECK(!obj.uvs.empty(), spec.mesh_path << ": a texture was given but the mesh has no texture coordinates");
      material.image = std::make_shared<ImageTexture>(ImageTexture::Load(spec.texture_path));
    }
    scene->Add(std::make_unique<TriangleMesh>(std::move(obj.vertices), std::move(obj.faces), std::move(obj.uvs), "mesh"),
               std::move(material), SurfaceRole::kObject);
  } else {
    MVS2_THROW("unknown scene '" << spec.kind << "'; known: objects, blocks, terrain, mesh");
  }
}

// The target and object radius of a group of objects with this box: the cameras frame the group.
void SetTarget(const Eigen::AlignedBox3d& objects, Scene* scene) {
  scene->target = Eigen::Vector3d(objects.center().x(), objects.center().y(), 0.4 * objects.max().z());
  scene->object_radius = 0;
  for (int i = 0; i < 8; ++i) {
    const Eigen::Vector3d corner(i & 1 ? objects.max().x() : objects.min().x(), i & 2 ? objects.max().y() : objects.min().y(),
                                 i & 4 ? objects.max().z() : objects.min().z());
    scene->object_radius = std::max(scene->object_radius, (corner - scene->target).norm());
  }
}

// The street of BuildScene: `scene` holds the first group (box `group`), at x = 0.
Scene BuildStreet(const SceneSpec& spec, const Eigen::AlignedBox3d& group, Scene scene) {
  SetTarget(group, &scene);
  const double r = scene.object_radius;
  MVS2_CHECK(spec.street_camera_distance > 0,
             "scene: a street needs street_camera_distance > 0, got " << spec.street_camera_distance);
  // Groups a small gap apart, far enough past the ends that the end cameras' side views still see objects
  // (at 55 degrees a view spans about its distance to the facade across): half the line, plus the cameras'
  // distance, plus a group.
  const double period = group.sizes().x() + 0.25 * r;
  const double reach = 0.5 * spec.street_length + spec.street_camera_distance + r;
  const int side = static_cast<int>(std::ceil(reach / period));
  Eigen::AlignedBox3d objects = group;
  for (int k = -side; k <= side; ++k) {
    if (k == 0) continue;
    const size_t first = scene.size();
    AddObjects(spec, HashCombine(spec.seed, 0x57AEE7 + static_cast<uint64_t>(k + side)), Eigen::Vector3d(k * period, 0, 0),
               &scene);
    for (size_t i = first; i < scene.size(); ++i) objects.extend(scene.object(i).bounds);
  }
  const double margin = 0.15 * r;
  scene.roi = Eigen::AlignedBox3d(Eigen::Vector3d(objects.min().x() - margin, objects.min().y() - margin, -0.02 * r),
                                  Eigen::Vector3d(objects.max().x() + margin, objects.max().y() + margin, objects.max().z() + margin));
  // The facade just behind the objects (outside the evaluation region), as high as the cameras see over the
  // objects; the ground strip from behind the cameras to the facade; both as long as the row of groups.
  const double x0 = objects.min().x() - r, length = objects.sizes().x() + 2 * r;
  const double facade_y = scene.roi.max().y() + 0.35 * r;
  const double near_y = scene.target.y() - spec.street_camera_distance - r;
  const double height = objects.max().z() + spec.street_camera_distance;
  const uint64_t seed = spec.seed;
  scene.Add(std::make_unique<Rectangle>(Eigen::Vector3d(x0, near_y, 0), Eigen::Vector3d(length, 0, 0),
                                        Eigen::Vector3d(0, facade_y - near_y, 0), "ground_strip"),
            Solid(HashCombine(seed, 901), 0.22 * r / 1.8, Eigen::Vector3d(0.55, 0.45, 0.25), Eigen::Vector3d(0.25, 0.5, 0.2)),
            SurfaceRole::kGround);
  scene.Add(std::make_unique<Rectangle>(Eigen::Vector3d(x0, facade_y, 0), Eigen::Vector3d(length, 0, 0),
                                        Eigen::Vector3d(0, 0, height), "facade_wall"),
            Solid(HashCombine(seed, 902), 0.45 * r / 1.8, Eigen::Vector3d(0.3, 0.35, 0.6), Eigen::Vector3d(0.75, 0.7, 0.55)),
            SurfaceRole::kBackdrop);
  return scene;
}

}  // namespace

const char* SurfaceRoleName(SurfaceRole role) {
  switch (role) {
    case SurfaceRole::kObject: return "object";
    case SurfaceRole::kGround: return "ground";
    case SurfaceRole::kBackdrop: return "backdrop";
  }
  return "?";
}

void Scene::Add(std::unique_ptr<Shape> shape, Material material, SurfaceRole role) {
  SceneObject object;
  object.bounds = shape->Bounds();
  const double pad = 1e-9 * (1.0 + object.bounds.max().cwiseAbs().maxCoeff() + object.bounds.min().cwiseAbs().maxCoeff());
  object.padded = Eigen::AlignedBox3d(object.bounds.min() - Eigen::Vector3d::Constant(pad),
                                      object.bounds.max() + Eigen::Vector3d::Constant(pad));
  object.shape = std::move(shape);
  object.material = std::move(material);
  object.role = role;
  objects_.push_back(std::move(object));
}

bool Scene::Intersect(const Ray& ray, double t_min, double t_max, SurfaceHit* hit) const {
  const Eigen::Vector3d inv_dir = ray.dir.cwiseInverse();
  bool found = false;
  for (size_t i = 0; i < objects_.size(); ++i) {
    const SceneObject& object = objects_[i];
    if (!RayHitsBox(ray, inv_dir, object.padded, t_min, t_max)) continue;
    if (object.shape->Intersect(ray, t_min, t_max, hit)) {
      t_max = hit->t;
      hit->shape = static_cast<int>(i);
      found = true;
    }
  }
  return found;
}

bool Scene::IntersectBruteForce(const Ray& ray, double t_min, double t_max, SurfaceHit* hit) const {
  bool found = false;
  for (size_t i = 0; i < objects_.size(); ++i) {
    const Shape* shape = objects_[i].shape.get();
    const auto* mesh = dynamic_cast<const TriangleMesh*>(shape);
    const bool got = mesh != nullptr ? mesh->IntersectBruteForce(ray, t_min, t_max, hit)
                                     : shape->Intersect(ray, t_min, t_max, hit);
    if (got) {
      t_max = hit->t;
      hit->shape = static_cast<int>(i);
      found = true;
    }
  }
  return found;
}

bool Scene::Occluded(const Ray& ray, double t_min, double t_max) const {
  SurfaceHit hit;
  const Eigen::Vector3d inv_dir = ray.dir.cwiseInverse();
  for (const SceneObject& object : objects_) {
    if (!RayHitsBox(ray, inv_dir, object.padded, t_min, t_max)) continue;
    if (object.shape->Intersect(ray, t_min, t_max, &hit)) return true;
  }
  return false;
}

Eigen::Vector3d Scene::Albedo(const SurfaceHit& hit) const {
  const Material& material = objects_[hit.shape].material;
  if (material.image) return material.image->Lookup(hit.uv);
  return material.solid.Albedo(hit.point);
}

Eigen::Vector3d Scene::Shade(const SurfaceHit& hit, bool shadows) const {
  double lit = std::max(0.0, hit.shading_normal.dot(light_dir));
  if (lit > 0 && shadows) {
    Ray shadow_ray;
    shadow_ray.dir = light_dir;
    const double scale = 1.0 + hit.point.norm();
    shadow_ray.origin = hit.point + 1e-7 * scale * hit.normal;
    if (Occluded(shadow_ray, 1e-7 * scale, 1e30)) lit = 0;
  }
  return Albedo(hit) * (ambient + diffuse * lit);
}

Eigen::AlignedBox3d Scene::Bounds() const {
  Eigen::AlignedBox3d box;
  for (const SceneObject& object : objects_) box.extend(object.bounds);
  return box;
}

const std::vector<std::string>& SceneKinds() {
  static const std::vector<std::string> kinds = {"objects", "blocks", "terrain", "mesh"};
  return kinds;
}

Scene BuildScene(const SceneSpec& spec) {
  MVS2_CHECK(spec.street_length >= 0, "scene: street_length must not be negative, got " << spec.street_length);
  Scene scene;
  scene.name = spec.kind;
  AddObjects(spec, spec.seed, Eigen::Vector3d::Zero(), &scene);

  Eigen::AlignedBox3d objects;
  for (size_t i = 0; i < scene.size(); ++i) objects.extend(scene.object(i).bounds);
  if (spec.street_length > 0) return BuildStreet(spec, objects, std::move(scene));
  SetTarget(objects, &scene);
  // The evaluation region: the objects and a margin of ground around them.
  const double margin = 0.15 * scene.object_radius;
  scene.roi = Eigen::AlignedBox3d(Eigen::Vector3d(objects.min().x() - margin, objects.min().y() - margin, -0.02 * scene.object_radius),
                                  Eigen::Vector3d(objects.max().x() + margin, objects.max().y() + margin, objects.max().z() + margin));

  const double radius = spec.backdrop_radius > 0 ? spec.backdrop_radius : 5.0 * scene.object_radius;
  MVS2_CHECK(radius > 1.5 * scene.object_radius, "backdrop radius " << radius << " is too close to the objects (radius "
                                                                    << scene.object_radius << ")");
  const uint64_t seed = spec.seed;
  scene.Add(std::make_unique<Disc>(Eigen::Vector3d(0, 0, 0), radius),
            Solid(HashCombine(seed, 901), 0.22 * scene.object_radius / 1.8, Eigen::Vector3d(0.55, 0.45, 0.25),
                  Eigen::Vector3d(0.25, 0.5, 0.2)),
            SurfaceRole::kGround);
  scene.Add(std::make_unique<CylinderWall>(radius, 0.9 * radius),
            Solid(HashCombine(seed, 902), 0.45 * scene.object_radius / 1.8, Eigen::Vector3d(0.3, 0.35, 0.6),
                  Eigen::Vector3d(0.75, 0.7, 0.55)),
            SurfaceRole::kBackdrop);
  return scene;
}

}  // namespace synth
}  // namespace mvs2
