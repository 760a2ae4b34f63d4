// Exact geometry of the synthetic scenes: rays, analytic shapes and triangle meshes with a BVH.
//
// World frame: +Z up, the ground is the plane z = 0. Every shape answers the nearest ray hit, its bounding box,
// its area and uniform samples of its surface, which is all the renderer and the ground truth need.
#pragma once

#include <cstdint>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace mvs2 {
namespace synth {

struct Ray {
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  Eigen::Vector3d dir = Eigen::Vector3d::UnitZ();  // unit length
};

struct SurfaceHit {
  double t = 0.0;                                         // distance along the ray
  Eigen::Vector3d point = Eigen::Vector3d::Zero();
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();      // exact geometric normal, unit, facing the ray origin
  Eigen::Vector3d shading_normal = Eigen::Vector3d::UnitZ();  // smoothed for meshes, else the geometric one
  Eigen::Vector2d uv = Eigen::Vector2d::Zero();           // texture coordinates where the shape has them
  int shape = -1;                                         // index of the shape in its scene
};

// Uniform double in [0, 1) from a 64-bit engine, identical on every platform (unlike std distributions).
double UniformUnit(std::mt19937_64& rng);

// Ray-box slab test: true when the ray meets the box within (t_min, t_max).
bool RayHitsBox(const Ray& ray, const Eigen::Vector3d& inv_dir, const Eigen::AlignedBox3d& box, double t_min,
                double t_max);

class Shape {
 public:
  virtual ~Shape() = default;
  // The nearest hit with t in (t_min, t_max); fills `hit` (all but `shape`) and returns true when there is one.
  virtual bool Intersect(const Ray& ray, double t_min, double t_max, SurfaceHit* hit) const = 0;
  virtual Eigen::AlignedBox3d Bounds() const = 0;
  virtual double Area() const = 0;
  // A uniformly distributed surface point and its outward (or, for open surfaces, upward/inward) normal.
  virtual void Sample(std::mt19937_64& rng, Eigen::Vector3d* point, Eigen::Vector3d* normal) const = 0;
  // A JSON object describing the shape, for scene.json.
  virtual std::string ToJson() const = 0;
};

class Sphere : public Shape {
 public:
  Sphere(const Eigen::Vector3d& center, double radius);
  bool Intersect(const Ray& ray, double t_min, double t_max, SurfaceHit* hit) const override;
  Eigen::AlignedBox3d Bounds() const override;
  double Area() const override;
  void Sample(std::mt19937_64& rng, Eigen::Vector3d* point, Eigen::Vector3d* normal) const override;
  std::string ToJson() const override;

 private:
  Eigen::Vector3d center_;
  double radius_;
};

// A box with half extents `half`, rotated by `yaw` radians about the vertical axis through its centre.
class Box : public Shape {
 public:
  Box(const Eigen::Vector3d& center, const Eigen::Vector3d& half, double yaw);
  bool Intersect(const Ray& ray, double t_min, double t_max, SurfaceHit* hit) const override;
  Eigen::AlignedBox3d Bounds() const override;
  double Area() const override;
  void Sample(std::mt19937_64& rng, Eigen::Vector3d* point, Eigen::Vector3d* normal) const override;
  std::string ToJson() const override;

 private:
  Eigen::Vector3d center_, half_;
  double yaw_;
  Eigen::Matrix3d R_;  // local to world
};

// A closed vertical cylinder: axis along +Z from `base` up by `height`, with both caps.
class Cylinder : public Shape {
 public:
  Cylinder(const Eigen::Vector3d& base, double radius, double height);
  bool Intersect(const Ray& ray, double t_min, double t_max, SurfaceHit* hit) const override;
  Eigen::AlignedBox3d Bounds() const override;
  double Area() const override;
  void Sample(std::mt19937_64& rng, Eigen::Vector3d* point, Eigen::Vector3d* normal) const override;
  std::string ToJson() const override;

 private:
  Eigen::Vector3d base_;
  double radius_, height_;
};

// A horizontal disc at height z around (cx, cy): the ground. Two-sided.
class Disc : public Shape {
 public:
  Disc(const Eigen::Vector3d& center, double radius);
  bool Intersect(const Ray& ray, double t_min, double t_max, SurfaceHit* hit) const override;
  Eigen::AlignedBox3d Bounds() const override;
  double Area() const override;
  void Sample(std::mt19937_64& rng, Eigen::Vector3d* point, Eigen::Vector3d* normal) const override;
  std::string ToJson() const override;

 private:
  Eigen::Vector3d center_;
  double radius_;
};

// An open vertical cylinder around the vertical axis through (0, 0), seen from inside: the backdrop.
class CylinderWall : public Shape {
 public:
  CylinderWall(double radius, double height);
  bool Intersect(const Ray& ray, double t_min, double t_max, SurfaceHit* hit) const override;
  Eigen::AlignedBox3d Bounds() const override;
  double Area() const override;
  void Sample(std::mt19937_64& rng, Eigen::Vector3d* point, Eigen::Vector3d* normal) const override;
  std::string ToJson() const override;

 private:
  double radius_, height_;
};

// A flat rectangle (a parallelogram with perpendicular edges): the points corner + a * edge_u + b * edge_v for a, b
// in [0, 1]. Two-sided; its sampled normal is edge_u x edge_v. The street's ground strip and facade wall; `kind`
// names it in scene.json.
class Rectangle : public Shape {
 public:
  Rectangle(const Eigen::Vector3d& corner, const Eigen::Vector3d& edge_u, const Eigen::Vector3d& edge_v, std::string kind);
  bool Intersect(const Ray& ray, double t_min, double t_max, SurfaceHit* hit) const override;
  Eigen::AlignedBox3d Bounds() const override;
  double Area() const override;
  void Sample(std::mt19937_64& rng, Eigen::Vector3d* point, Eigen::Vector3d* normal) const override;
  std::string ToJson() const override;

 private:
  Eigen::Vector3d corner_, edge_u_, edge_v_, normal_;
  std::string kind_;
};

// A triangle mesh with optional per-vertex texture coordinates, accelerated by a bounding-volume hierarchy
// (median split on the longest axis, up to 4 triangles per leaf).
class TriangleMesh : public Shape {
 public:
  // `uvs` is empty or one per vertex (faces index vertices and uvs alike); `kind` names it in scene.json.
  TriangleMesh(std::vector<Eigen::Vector3d> vertices, std::vector<Eigen::Vector3i> faces,
               std::vector<Eigen::Vector2d> uvs, std::string kind);
  bool Intersect(const Ray& ray, double t_min, double t_max, SurfaceHit* hit) const override;
  Eigen::AlignedBox3d Bounds() const override { return bounds_; }
  double Area() const override { return area_; }
  void Sample(std::mt19937_64& rng, Eigen::Vector3d* point, Eigen::Vector3d* normal) const override;
  std::string ToJson() const override;

  size_t NumTriangles() const { return faces_.size(); }
  bool HasUvs() const { return !uvs_.empty(); }
  // The triangle-by-triangle intersection without the BVH (tests compare the two).
  bool IntersectBruteForce(const Ray& ray, double t_min, double t_max, SurfaceHit* hit) const;

 private:
  struct Node {
    Eigen::AlignedBox3d bounds;
    int left = -1, right = -1;  // children, or -1 for a leaf
    int first = 0, count = 0;   // a leaf's range in order_
  };
  int Build(int first, int count, std::vector<Eigen::Vector3d>& centroids);
  bool IntersectTriangle(int f, const Ray& ray, double t_min, double t_max, SurfaceHit* hit) const;
  void FinishHit(int f, const Ray& ray, double b1, double b2, SurfaceHit* hit) const;

  std::vector<Eigen::Vector3d> vertices_;
  std::vector<Eigen::Vector3i> faces_;
  std::vector<Eigen::Vector2d> uvs_;
  std::vector<Eigen::Vector3d> vertex_normals_;
  std::vector<int> order_;        // triangle indices in BVH leaf order
  std::vector<Node> nodes_;
  std::vector<double> area_cdf_;  // cumulative triangle areas
  Eigen::AlignedBox3d bounds_;
  double area_ = 0.0;
  std::string kind_;
};

// A smooth height field z = base_z + h(x, y) over a square of side `size` centred at (cx, cy): a sum of
// Gaussian bumps drawn from `seed`, tessellated into a grid of `resolution` x `resolution` cells, with
// vertical skirts down to base_z so it is a closed solid standing on the ground.
std::unique_ptr<TriangleMesh> MakeHeightField(const Eigen::Vector3d& center, double size, double max_height,
                                              int resolution, uint64_t seed);

// Reads a Wavefront OBJ (v, vt, f; polygons are fanned into triangles; negative indices allowed) into one
// vertex per distinct (position, uv) pair. Throws naming the file and line on malformed records.
struct ObjMesh {
  std::vector<Eigen::Vector3d> vertices;
  std::vector<Eigen::Vector2d> uvs;  // empty, or one per vertex
  std::vector<Eigen::Vector3i> faces;
};
ObjMesh ReadObj(const std::string& path);

}  // namespace synth
}  // namespace mvs2
