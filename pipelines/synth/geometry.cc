#include "pipelines/synth/geometry.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <map>
#include <numeric>
#include <sstream>

#include "core/error.h"

namespace mvs2 {
namespace synth {

namespace {

constexpr double kPi = 3.14159265358979323846;

// The normal facing the ray origin.
Eigen::Vector3d FaceRay(const Eigen::Vector3d& n, const Eigen::Vector3d& dir) { return n.dot(dir) > 0 ? -n : n; }

std::string Vec(const Eigen::Vector3d& v) {
  std::ostringstream out;
  out.precision(9);
  out << "[" << v.x() << ", " << v.y() << ", " << v.z() << "]";
  return out.str();
}

std::string Num(double v) {
  std::ostringstream out;
  out.precision(9);
  out << v;
  return out.str();
}

}  // namespace

double UniformUnit(std::mt19937_64& rng) { return static_cast<double>(rng() >> 11) * (1.0 / 9007199254740992.0); }

bool RayHitsBox(const Ray& ray, const Eigen::Vector3d& inv_dir, const Eigen::AlignedBox3d& box, double t_min,
                double t_max) {
  for (int a = 0; a < 3; ++a) {
    double t0 = (box.min()[a] - ray.origin[a]) * inv_dir[a];
    double t1 = (box.max()[a] - ray.origin[a]) * inv_dir[a];
    if (t0 > t1) std::swap(t0, t1);
    // NaN (0 * inf on a slab boundary) must not reject: max/min ignore a NaN second argument.
    t_min = std::max(t_min, t0);
    t_max = std::min(t_max, t1);
    if (t_max < t_min) return false;
  }
  return true;
}

// ---------------------------------------------------------------------------------------------- Sphere

Sphere::Sphere(const Eigen::Vector3d& center, double radius) : center_(center), radius_(radius) {
  MVS2_CHECK(radius > 0, "sphere radius must be positive, got " << radius);
}

bool Sphere::Intersect(const Ray& ray, double t_min, double t_max, SurfaceHit* hit) const {
  const Eigen::Vector3d oc = ray.origin - center_;
  const double b = oc.dot(ray.dir);
  const double c = oc.squaredNorm() - radius_ * radius_;
  const double disc = b * b - c;
  if (disc < 0) return false;
  const double s = std::sqrt(disc);
  double t = -b - s;
  if (t <= t_min || t >= t_max) t = -b + s;
  if (t <= t_min || t >= t_max) return false;
  hit->t = t;
  hit->point = ray.origin + t * ray.dir;
  hit->normal = FaceRay((hit->point - center_) / radius_, ray.dir);
  hit->shading_normal = hit->normal;
  return true;
}

Eigen::AlignedBox3d Sphere::Bounds() const {
  return Eigen::AlignedBox3d(center_ - Eigen::Vector3d::Constant(radius_), center_ + Eigen::Vector3d::Constant(radius_));
}

double Sphere::Area() const { return 4 * kPi * radius_ * radius_; }

void Sphere::Sample(std::mt19937_64& rng, Eigen::Vector3d* point, Eigen::Vector3d* normal) const {
  const double z = 2 * UniformUnit(rng) - 1;
  const double phi = 2 * kPi * UniformUnit(rng);
  const double r = std::sqrt(std::max(0.0, 1 - z * z));
  *normal = Eigen::Vector3d(r * std::cos(phi), r * std::sin(phi), z);
  *point = center_ + radius_ * *normal;
}

std::string Sphere::ToJson() const {
  return "{\"type\": \"sphere\", \"center\": " + Vec(center_) + ", \"radius\": " + Num(radius_) + "}";
}

// ---------------------------------------------------------------------------------------------- Box

Box::Box(const Eigen::Vector3d& center, const Eigen::Vector3d& half, double yaw)
    : center_(center), half_(half), yaw_(yaw), R_(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix()) {
  MVS2_CHECK(half.minCoeff() > 0, "box half extents must be positive, got [" << half.transpose() << "]");
}

bool Box::Intersect(const Ray& ray, double t_min, double t_max, SurfaceHit* hit) const {
  const Eigen::Vector3d o = R_.transpose() * (ray.origin - center_);
  const Eigen::Vector3d d = R_.transpose() * ray.dir;
  double t_near = -1e300, t_far = 1e300;
  int axis_near = 0, axis_far = 0;
  for (int a = 0; a < 3; ++a) {
    if (std::abs(d[a]) < 1e-300) {
      if (std::abs(o[a]) > half_[a]) return false;
      continue;
    }
    double t0 = (-half_[a] - o[a]) / d[a];
    double t1 = (half_[a] - o[a]) / d[a];
    if (t0 > t1) std::swap(t0, t1);
    if (t0 > t_near) {
      t_near = t0;
      axis_near = a;
    }
    if (t1 < t_far) {
      t_far = t1;
      axis_far = a;
    }
  }
  if (t_near > t_far) return false;
  double t = t_near;
  int axis = axis_near;
  if (t <= t_min || t >= t_max) {
    t = t_far;
    axis = axis_far;
  }
  if (t <= t_min || t >= t_max) return false;
  Eigen::Vector3d n_local = Eigen::Vector3d::Zero();
  n_local[axis] = 1;
  hit->t = t;
  hit->point = ray.origin + t * ray.dir;
  hit->normal = FaceRay(R_ * n_local, ray.dir);
  hit->shading_normal = hit->normal;
  return true;
}

Eigen::AlignedBox3d Box::Bounds() const {
  Eigen::AlignedBox3d box;
  for (int i = 0; i < 8; ++i) {
    const Eigen::Vector3d corner((i & 1 ? 1 : -1) * half_.x(), (i & 2 ? 1 : -1) * half_.y(), (i & 4 ? 1 : -1) * half_.z());
    box.extend(center_ + R_ * corner);
  }
  return box;
}

double Box::Area() const { return 8 * (half_.x() * half_.y() + half_.y() * half_.z() + half_.x() * half_.z()); }

void Box::Sample(std::mt19937_64& rng, Eigen::Vector3d* point, Eigen::Vector3d* normal) const {
  const double areas[3] = {half_.y() * half_.z(), half_.x() * half_.z(), half_.x() * half_.y()};  // per face / 4
  const double pick = UniformUnit(rng) * (areas[0] + areas[1] + areas[2]);
  const int axis = pick < areas[0] ? 0 : (pick < areas[0] + areas[1] ? 1 : 2);
  const double sign = UniformUnit(rng) < 0.5 ? -1.0 : 1.0;
  Eigen::Vector3d local;
  for (int a = 0; a < 3; ++a) local[a] = (2 * UniformUnit(rng) - 1) * half_[a];
  local[axis] = sign * half_[axis];
  Eigen::Vector3d n_local = Eigen::Vector3d::Zero();
  n_local[axis] = sign;
  *point = center_ + R_ * local;
  *normal = R_ * n_local;
}

std::string Box::ToJson() const {
  return "{\"type\": \"box\", \"center\": " + Vec(center_) + ", \"half_extents\": " + Vec(half_) +
         ", \"yaw_rad\": " + Num(yaw_) + "}";
}

// ---------------------------------------------------------------------------------------------- Cylinder

Cylinder::Cylinder(const Eigen::Vector3d& base, double radius, double height)
    : base_(base), radius_(radius), height_(height) {
  MVS2_CHECK(radius > 0 && height > 0, "cylinder radius and height must be positive, got " << radius << ", " << height);
}

bool Cylinder::Intersect(const Ray& ray, double t_min, double t_max, SurfaceHit* hit) const {
  const Eigen::Vector3d o = ray.origin - base_;
  const Eigen::Vector3d& d = ray.dir;
  double best = t_max;
  Eigen::Vector3d best_normal;
  bool found = false;
  const double a = d.x() * d.x() + d.y() * d.y();
  if (a > 1e-300) {
    const double b = o.x() * d.x() + o.y() * d.y();
    const double c = o.x() * o.x() + o.y() * o.y() - radius_ * radius_;
    const double disc = b * b - a * c;
    if (disc >= 0) {
      const double s = std::sqrt(disc);
      for (const double t : {(-b - s) / a, (-b + s) / a}) {
        if (t <= t_min || t >= best) continue;
        const double z = o.z() + t * d.z();
        if (z < 0 || z > height_) continue;
        best = t;
        best_normal = Eigen::Vector3d(o.x() + t * d.x(), o.y() + t * d.y(), 0) / radius_;
        found = true;
        break;
      }
    }
  }
  if (std::abs(d.z()) > 1e-300) {
    for (const double cap_z : {0.0, height_}) {
      const double t = (cap_z - o.z()) / d.z();
      if (t <= t_min || t >= best) continue;
      const double x = o.x() + t * d.x(), y = o.y() + t * d.y();
      if (x * x + y * y > radius_ * radius_) continue;
      best = t;
      best_normal = Eigen::Vector3d(0, 0, cap_z > 0 ? 1 : -1);
      found = true;
    }
  }
  if (!found) return false;
  hit->t = best;
  hit->point = ray.origin + best * d;
  hit->normal = FaceRay(best_normal, d);
  hit->shading_normal = hit->normal;
  return true;
}

Eigen::AlignedBox3d Cylinder::Bounds() const {
  return Eigen::AlignedBox3d(base_ - Eigen::Vector3d(radius_, radius_, 0), base_ + Eigen::Vector3d(radius_, radius_, height_));
}

double Cylinder::Area() const { return 2 * kPi * radius_ * height_ + 2 * kPi * radius_ * radius_; }

void Cylinder::Sample(std::mt19937_64& rng, Eigen::Vector3d* point, Eigen::Vector3d* normal) const {
  const double side = 2 * kPi * radius_ * height_;
  const double pick = UniformUnit(rng) * Area();
  const double phi = 2 * kPi * UniformUnit(rng);
  if (pick < side) {
    *normal = Eigen::Vector3d(std::cos(phi), std::sin(phi), 0);
    *point = base_ + radius_ * *normal + Eigen::Vector3d(0, 0, height_ * UniformUnit(rng));
  } else {
    const bool top = pick < side + kPi * radius_ * radius_;
    const double r = radius_ * std::sqrt(UniformUnit(rng));
    *point = base_ + Eigen::Vector3d(r * std::cos(phi), r * std::sin(phi), top ? height_ : 0.0);
    *normal = Eigen::Vector3d(0, 0, top ? 1 : -1);
  }
}

std::string Cylinder::ToJson() const {
  return "{\"type\": \"cylinder\", \"base\": " + Vec(base_) + ", \"radius\": " + Num(radius_) +
         ", \"height\": " + Num(height_) + "}";
}

// ---------------------------------------------------------------------------------------------- Disc

Disc::Disc(const Eigen::Vector3d& center, double radius) : center_(center), radius_(radius) {
  MVS2_CHECK(radius > 0, "disc radius must be positive, got " << radius);
}

bool Disc::Intersect(const Ray& ray, double t_min, double t_max, SurfaceHit* hit) const {
  if (std::abs(ray.dir.z()) < 1e-300) return false;
  const double t = (center_.z() - ray.origin.z()) / ray.dir.z();
  if (t <= t_min || t >= t_max) return false;
  const Eigen::Vector3d p = ray.origin + t * ray.dir;
  if ((p - center_).squaredNorm() > radius_ * radius_) return false;
  hit->t = t;
  hit->point = Eigen::Vector3d(p.x(), p.y(), center_.z());
  hit->normal = FaceRay(Eigen::Vector3d::UnitZ(), ray.dir);
  hit->shading_normal = hit->normal;
  return true;
}

Eigen::AlignedBox3d Disc::Bounds() const {
  return Eigen::AlignedBox3d(center_ - Eigen::Vector3d(radius_, radius_, 0), center_ + Eigen::Vector3d(radius_, radius_, 0));
}

double Disc::Area() const { return kPi * radius_ * radius_; }

void Disc::Sample(std::mt19937_64& rng, Eigen::Vector3d* point, Eigen::Vector3d* normal) const {
  const double r = radius_ * std::sqrt(UniformUnit(rng));
  const double phi = 2 * kPi * UniformUnit(rng);
  *point = center_ + Eigen::Vector3d(r * std::cos(phi), r * std::sin(phi), 0);
  *normal = Eigen::Vector3d::UnitZ();
}

std::string Disc::ToJson() const {
  return "{\"type\": \"ground_disc\", \"center\": " + Vec(center_) + ", \"radius\": " + Num(radius_) + "}";
}

// ---------------------------------------------------------------------------------------------- CylinderWall

CylinderWall::CylinderWall(double radius, double height) : radius_(radius), height_(height) {
  MVS2_CHECK(radius > 0 && height > 0, "wall radius and height must be positive, got " << radius << ", " << height);
}

bool CylinderWall::Intersect(const Ray& ray, double t_min, double t_max, SurfaceHit* hit) const {
  const Eigen::Vector3d& o = ray.origin;
  const Eigen::Vector3d& d = ray.dir;
  const double a = d.x() * d.x() + d.y() * d.y();
  if (a < 1e-300) return false;
  const double b = o.x() * d.x() + o.y() * d.y();
  const double c = o.x() * o.x() + o.y() * o.y() - radius_ * radius_;
  const double disc = b * b - a * c;
  if (disc < 0) return false;
  const double s = std::sqrt(disc);
  for (const double t : {(-b - s) / a, (-b + s) / a}) {
    if (t <= t_min || t >= t_max) continue;
    const double z = o.z() + t * d.z();
    if (z < 0 || z > height_) continue;
    hit->t = t;
    hit->point = o + t * d;
    hit->normal = FaceRay(Eigen::Vector3d(hit->point.x(), hit->point.y(), 0) / radius_, d);
    hit->shading_normal = hit->normal;
    return true;
  }
  return false;
}

Eigen::AlignedBox3d CylinderWall::Bounds() const {
  return Eigen::AlignedBox3d(Eigen::Vector3d(-radius_, -radius_, 0), Eigen::Vector3d(radius_, radius_, height_));
}

double CylinderWall::Area() const { return 2 * kPi * radius_ * height_; }

void CylinderWall::Sample(std::mt19937_64& rng, Eigen::Vector3d* point, Eigen::Vector3d* normal) const {
  const double phi = 2 * kPi * UniformUnit(rng);
  *point = Eigen::Vector3d(radius_ * std::cos(phi), radius_ * std::sin(phi), height_ * UniformUnit(rng));
  *normal = Eigen::Vector3d(-std::cos(phi), -std::sin(phi), 0);  // towards the inside, where the cameras are
}

std::string CylinderWall::ToJson() const {
  return "{\"type\": \"backdrop_wall\", \"radius\": " + Num(radius_) + ", \"height\": " + Num(height_) + "}";
}

// ---------------------------------------------------------------------------------------------- Rectangle

Rectangle::Rectangle(const Eigen::Vector3d& corner, const Eigen::Vector3d& edge_u, const Eigen::Vector3d& edge_v,
                     std::string kind)
    : corner_(corner), edge_u_(edge_u), edge_v_(edge_v), kind_(std::move(kind)) {
  MVS2_CHECK(edge_u.norm() > 0 && edge_v.norm() > 0, kind_ << " rectangle: edges must have positive length, got "
                                                           << edge_u.norm() << " and " << edge_v.norm());
  MVS2_CHECK(std::abs(edge_u.normalized().dot(edge_v.normalized())) < 1e-9,
             kind_ << " rectangle: edges must be perpendicular, got cosine " << edge_u.normalized().dot(edge_v.normalized()));
  normal_ = edge_u.cross(edge_v).normalized();
}

bool Rectangle::Intersect(const Ray& ray, double t_min, double t_max, SurfaceHit* hit) const {
  const double denominator = normal_.dot(ray.dir);
  if (std::abs(denominator) < 1e-300) return false;
  const double t = normal_.dot(corner_ - ray.origin) / denominator;
  if (t <= t_min || t >= t_max) return false;
  const Eigen::Vector3d offset = ray.origin + t * ray.dir - corner_;
  const double a = offset.dot(edge_u_) / edge_u_.squaredNorm();
  const double b = offset.dot(edge_v_) / edge_v_.squaredNorm();
  if (a < 0 || a > 1 || b < 0 || b > 1) return false;
  hit->t = t;
  // On the plane exactly, as Disc does, so that a sample and a hit of one point agree.
  hit->point = corner_ + a * edge_u_ + b * edge_v_;
  hit->normal = FaceRay(normal_, ray.dir);
  hit->shading_normal = hit->normal;
  return true;
}

Eigen::AlignedBox3d Rectangle::Bounds() const {
  Eigen::AlignedBox3d box(corner_);
  box.extend(corner_ + edge_u_);
  box.extend(corner_ + edge_v_);
  box.extend(corner_ + edge_u_ + edge_v_);
  return box;
}

double Rectangle::Area() const { return edge_u_.norm() * edge_v_.norm(); }

void Rectangle::Sample(std::mt19937_64& rng, Eigen::Vector3d* point, Eigen::Vector3d* normal) const {
  const double a = UniformUnit(rng);
  const double b = UniformUnit(rng);
  *point = corner_ + a * edge_u_ + b * edge_v_;
  *normal = normal_;
}

std::string Rectangle::ToJson() const {
  return "{\"type\": \"" + kind_ + "\", \"corner\": " + Vec(corner_) + ", \"edge_u\": " + Vec(edge_u_) +
         ", \"edge_v\": " + Vec(edge_v_) + "}";
}

// ---------------------------------------------------------------------------------------------- TriangleMesh

TriangleMesh::TriangleMesh(std::vector<Eigen::Vector3d> vertices, std::vector<Eigen::Vector3i> faces,
                           std::vector<Eigen::Vector2d> uvs, std::string kind)
    : vertices_(std::move(vertices)), faces_(std::move(faces)), uvs_(std::move(uvs)), kind_(std::move(kind)) {
  MVS2_CHECK(!faces_.empty(), kind_ << " mesh has no triangles");
  MVS2_CHECK(uvs_.empty() || uvs_.size() == vertices_.size(),
             kind_ << " mesh has " << uvs_.size() << " uvs for " << vertices_.size() << " vertices");
  const int n = static_cast<int>(vertices_.size());
  vertex_normals_.assign(vertices_.size(), Eigen::Vector3d::Zero());
  area_cdf_.reserve(faces_.size());
  std::vector<Eigen::Vector3d> centroids(faces_.size());
  for (size_t f = 0; f < faces_.size(); ++f) {
    const Eigen::Vector3i& face = faces_[f];
    for (int k = 0; k < 3; ++k) {
      MVS2_CHECK(face[k] >= 0 && face[k] < n, kind_ << " mesh face " << f << " indexes vertex " << face[k] << " of " << n);
    }
    const Eigen::Vector3d cross = (vertices_[face[1]] - vertices_[face[0]]).cross(vertices_[face[2]] - vertices_[face[0]]);
    for (int k = 0; k < 3; ++k) vertex_normals_[face[k]] += cross;  // area-weighted
    area_ += 0.5 * cross.norm();
    area_cdf_.push_back(area_);
    centroids[f] = (vertices_[face[0]] + vertices_[face[1]] + vertices_[face[2]]) / 3.0;
    for (int k = 0; k < 3; ++k) bounds_.extend(vertices_[face[k]]);
  }
  MVS2_CHECK(area_ > 0, kind_ << " mesh has zero area");
  for (Eigen::Vector3d& normal : vertex_normals_) {
    if (normal.norm() > 0) normal.normalize();
  }
  order_.resize(faces_.size());
  std::iota(order_.begin(), order_.end(), 0);
  nodes_.reserve(2 * faces_.size() / 2 + 1);
  Build(0, static_cast<int>(faces_.size()), centroids);
}

int TriangleMesh::Build(int first, int count, std::vector<Eigen::Vector3d>& centroids) {
  const int index = static_cast<int>(nodes_.size());
  nodes_.emplace_back();
  Eigen::AlignedBox3d bounds, centroid_bounds;
  for (int i = first; i < first + count; ++i) {
    const Eigen::Vector3i& face = faces_[order_[i]];
    for (int k = 0; k < 3; ++k) bounds.extend(vertices_[face[k]]);
    centroid_bounds.extend(centroids[order_[i]]);
  }
  nodes_[index].bounds = bounds;
  const Eigen::Vector3d extent = centroid_bounds.sizes();
  int axis = 0;
  extent.maxCoeff(&axis);
  if (count <= 4 || extent[axis] <= 0) {
    nodes_[index].first = first;
    nodes_[index].count = count;
    return index;
  }
  const int mid = first + count / 2;
  std::nth_element(order_.begin() + first, order_.begin() + mid, order_.begin() + first + count, [&](int a, int b) {
    return centroids[a][axis] < centroids[b][axis] || (centroids[a][axis] == centroids[b][axis] && a < b);
  });
  const int left = Build(first, mid - first, centroids);
  const int right = Build(mid, first + count - mid, centroids);
  nodes_[index].left = left;
  nodes_[index].right = right;
  return index;
}

bool TriangleMesh::IntersectTriangle(int f, const Ray& ray, double t_min, double t_max, SurfaceHit* hit) const {
  // Moller-Trumbore.
  const Eigen::Vector3i& face = faces_[f];
  const Eigen::Vector3d& v0 = vertices_[face[0]];
  const Eigen::Vector3d e1 = vertices_[face[1]] - v0;
  const Eigen::Vector3d e2 = vertices_[face[2]] - v0;
  const Eigen::Vector3d p = ray.dir.cross(e2);
  const double det = e1.dot(p);
  if (std::abs(det) < 1e-300) return false;
  const double inv = 1.0 / det;
  const Eigen::Vector3d s = ray.origin - v0;
  const double b1 = s.dot(p) * inv;
  if (b1 < 0 || b1 > 1) return false;
  const Eigen::Vector3d q = s.cross(e1);
  const double b2 = ray.dir.dot(q) * inv;
  if (b2 < 0 || b1 + b2 > 1) return false;
  const double t = e2.dot(q) * inv;
  if (t <= t_min || t >= t_max) return false;
  hit->t = t;
  hit->uv = Eigen::Vector2d(b1, b2);  // barycentrics until FinishHit
  return true;
}

void TriangleMesh::FinishHit(int f, const Ray& ray, double b1, double b2, SurfaceHit* hit) const {
  const Eigen::Vector3i& face = faces_[f];
  const double b0 = 1 - b1 - b2;
  hit->point = ray.origin + hit->t * ray.dir;
  const Eigen::Vector3d geometric =
      (vertices_[face[1]] - vertices_[face[0]]).cross(vertices_[face[2]] - vertices_[face[0]]).normalized();
  hit->normal = FaceRay(geometric, ray.dir);
  Eigen::Vector3d shading = b0 * vertex_normals_[face[0]] + b1 * vertex_normals_[face[1]] + b2 * vertex_normals_[face[2]];
  if (shading.norm() > 1e-12) {
    shading.normalize();
    hit->shading_normal = shading.dot(hit->normal) < 0 ? -shading : shading;
  } else {
    hit->shading_normal = hit->normal;
  }
  hit->uv = uvs_.empty() ? Eigen::Vector2d::Zero() : Eigen::Vector2d(b0 * uvs_[face[0]] + b1 * uvs_[face[1]] + b2 * uvs_[face[2]]);
}

bool TriangleMesh::Intersect(const Ray& ray, double t_min, double t_max, SurfaceHit* hit) const {
  const Eigen::Vector3d inv_dir = ray.dir.cwiseInverse();
  int stack[128];
  int top = 0;
  stack[top++] = 0;
  int best_face = -1;
  double best_t = t_max;
  Eigen::Vector2d best_bary;
  SurfaceHit candidate;
  while (top > 0) {
    const Node& node = nodes_[stack[--top]];
    if (!RayHitsBox(ray, inv_dir, node.bounds, t_min, best_t)) continue;
    if (node.left < 0) {
      for (int i = node.first; i < node.first + node.count; ++i) {
        if (IntersectTriangle(order_[i], ray, t_min, best_t, &candidate)) {
          best_t = candidate.t;
          best_face = order_[i];
          best_bary = candidate.uv;
        }
      }
    } else {
      MVS2_CHECK(top + 2 <= 128, kind_ << " mesh BVH is deeper than the traversal stack");
      stack[top++] = node.right;
      stack[top++] = node.left;
    }
  }
  if (best_face < 0) return false;
  hit->t = best_t;
  FinishHit(best_face, ray, best_bary.x(), best_bary.y(), hit);
  return true;
}

bool TriangleMesh::IntersectBruteForce(const Ray& ray, double t_min, double t_max, SurfaceHit* hit) const {
  int best_face = -1;
  double best_t = t_max;
  Eigen::Vector2d best_bary;
  SurfaceHit candidate;
  for (int f = 0; f < static_cast<int>(faces_.size()); ++f) {
    if (IntersectTriangle(f, ray, t_min, best_t, &candidate)) {
      best_t = candidate.t;
      best_face = f;
      best_bary = candidate.uv;
    }
  }
  if (best_face < 0) return false;
  hit->t = best_t;
  FinishHit(best_face, ray, best_bary.x(), best_bary.y(), hit);
  return true;
}

void TriangleMesh::Sample(std::mt19937_64& rng, Eigen::Vector3d* point, Eigen::Vector3d* normal) const {
  const double pick = UniformUnit(rng) * area_;
  const size_t f = std::min(faces_.size() - 1,
                            static_cast<size_t>(std::upper_bound(area_cdf_.begin(), area_cdf_.end(), pick) - area_cdf_.begin()));
  double u = UniformUnit(rng), v = UniformUnit(rng);
  if (u + v > 1) {
    u = 1 - u;
    v = 1 - v;
  }
  const Eigen::Vector3i& face = faces_[f];
  const Eigen::Vector3d e1 = vertices_[face[1]] - vertices_[face[0]];
  const Eigen::Vector3d e2 = vertices_[face[2]] - vertices_[face[0]];
  *point = vertices_[face[0]] + u * e1 + v * e2;
  *normal = e1.cross(e2).normalized();
}

std::string TriangleMesh::ToJson() const {
  std::ostringstream out;
  out << "{\"type\": \"" << kind_ << "\", \"triangles\": " << faces_.size() << ", \"vertices\": " << vertices_.size()
      << ", \"bounds_min\": " << Vec(bounds_.min()) << ", \"bounds_max\": " << Vec(bounds_.max()) << "}";
  return out.str();
}

// ---------------------------------------------------------------------------------------------- Height field

std::unique_ptr<TriangleMesh> MakeHeightField(const Eigen::Vector3d& center, double size, double max_height,
                                              int resolution, uint64_t seed) {
  MVS2_CHECK(size > 0 && max_height > 0 && resolution >= 2,
             "height field needs positive size and height and resolution >= 2, got " << size << ", " << max_height
                                                                                    << ", " << resolution);
  std::mt19937_64 rng(seed);
  struct Bump {
    Eigen::Vector2d c;
    double sigma, amplitude;
  };
  std::vector<Bump> bumps;
  for (int i = 0; i < 7; ++i) {
    bumps.push_back({Eigen::Vector2d((UniformUnit(rng) - 0.5) * 0.8 * size, (UniformUnit(rng) - 0.5) * 0.8 * size),
                     size * (0.08 + 0.12 * UniformUnit(rng)), (i == 0 ? 1.0 : 0.3 + 0.5 * UniformUnit(rng))});
  }
  const double base_thickness = 0.08 * max_height;
  auto height = [&](double x, double y) {
    double h = 0;
    for (const Bump& b : bumps) {
      h += b.amplitude * std::exp(-((x - b.c.x()) * (x - b.c.x()) + (y - b.c.y()) * (y - b.c.y())) / (2 * b.sigma * b.sigma));
    }
    return h;
  };
  // Normalise so the highest grid point reaches max_height.
  double peak = 0;
  for (int j = 0; j <= resolution; ++j)
    for (int i = 0; i <= resolution; ++i)
      peak = std::max(peak, height(size * (i / double(resolution) - 0.5), size * (j / double(resolution) - 0.5)));
  const double scale = (max_height - base_thickness) / peak;

  std::vector<Eigen::Vector3d> vertices;
  std::vector<Eigen::Vector3i> faces;
  const int row = resolution + 1;
  for (int j = 0; j <= resolution; ++j) {
    for (int i = 0; i <= resolution; ++i) {
      const double x = size * (i / double(resolution) - 0.5), y = size * (j / double(resolution) - 0.5);
      vertices.emplace_back(center.x() + x, center.y() + y, center.z() + base_thickness + scale * height(x, y));
    }
  }
  for (int j = 0; j < resolution; ++j) {
    for (int i = 0; i < resolution; ++i) {
      const int a = j * row + i, b = a + 1, c = a + row, d = c + 1;
      faces.emplace_back(a, b, d);
      faces.emplace_back(a, d, c);
    }
  }
  // Skirts: the border ring of top vertices joined to a copy at the base.
  std::vector<int> ring;
  for (int i = 0; i < resolution; ++i) ring.push_back(i);
  for (int j = 0; j < resolution; ++j) ring.push_back(j * row + resolution);
  for (int i = resolution; i > 0; --i) ring.push_back(resolution * row + i);
  for (int j = resolution; j > 0; --j) ring.push_back(j * row);
  const int base_first = static_cast<int>(vertices.size());
  for (const int v : ring) vertices.emplace_back(vertices[v].x(), vertices[v].y(), center.z());
  const int n = static_cast<int>(ring.size());
  for (int k = 0; k < n; ++k) {
    const int top0 = ring[k], top1 = ring[(k + 1) % n];
    const int bottom0 = base_first + k, bottom1 = base_first + (k + 1) % n;
    faces.emplace_back(top0, bottom0, bottom1);
    faces.emplace_back(top0, bottom1, top1);
  }
  return std::make_unique<TriangleMesh>(std::move(vertices), std::move(faces), std::vector<Eigen::Vector2d>(), "height_field");
}

// ---------------------------------------------------------------------------------------------- OBJ

ObjMesh ReadObj(const std::string& path) {
  std::ifstream in(path);
  MVS2_CHECK(in.good(), "cannot open OBJ file " << path);
  std::vector<Eigen::Vector3d> positions;
  std::vector<Eigen::Vector2d> texcoords;
  std::map<std::pair<int, int>, int> vertex_of;
  ObjMesh mesh;
  bool all_have_uv = true;
  std::string line;
  int line_number = 0;
  auto resolve = [&](int index, size_t count, const char* what) {
    const int resolved = index < 0 ? static_cast<int>(count) + index : index - 1;
    MVS2_CHECK(index != 0 && resolved >= 0 && resolved < static_cast<int>(count),
               path << ":" << line_number << ": " << what << " index " << index << " out of range (" << count << " defined)");
    return resolved;
  };
  while (std::getline(in, line)) {
    ++line_number;
    std::istringstream tokens(line);
    std::string tag;
    if (!(tokens >> tag) || tag[0] == '#') continue;
    if (tag == "v") {
      Eigen::Vector3d v;
      MVS2_CHECK(static_cast<bool>(tokens >> v.x() >> v.y() >> v.z()), path << ":" << line_number << ": bad vertex '" << line << "'");
      positions.push_back(v);
    } else if (tag == "vt") {
      Eigen::Vector2d t;
      MVS2_CHECK(static_cast<bool>(tokens >> t.x() >> t.y()), path << ":" << line_number << ": bad texture coordinate '" << line << "'");
      texcoords.push_back(t);
    } else if (tag == "f") {
      std::vector<int> polygon;
      std::string corner;
      while (tokens >> corner) {
        int vi = 0, ti = 0;
        const size_t slash = corner.find('/');
        try {
          vi = std::stoi(corner.substr(0, slash));
          if (slash != std::string::npos && slash + 1 < corner.size() && corner[slash + 1] != '/') {
            ti = std::stoi(corner.substr(slash + 1));
          }
        } catch (const std::exception&) {
          MVS2_THROW(path << ":" << line_number << ": bad face corner '" << corner << "'");
        }
        const int v = resolve(vi, positions.size(), "vertex");
        const int t = ti != 0 ? resolve(ti, texcoords.size(), "texture coordinate") : -1;
        if (t < 0) all_have_uv = false;
        const auto key = std::make_pair(v, t);
        auto it = vertex_of.find(key);
        if (it == vertex_of.end()) {
          it = vertex_of.emplace(key, static_cast<int>(mesh.vertices.size())).first;
          mesh.vertices.push_back(positions[v]);
          mesh.uvs.push_back(t >= 0 ? texcoords[t] : Eigen::Vector2d::Zero());
        }
        polygon.push_back(it->second);
      }
      MVS2_CHECK(polygon.size() >= 3, path << ":" << line_number << ": face with " << polygon.size() << " corners");
      for (size_t k = 1; k + 1 < polygon.size(); ++k) mesh.faces.emplace_back(polygon[0], polygon[k], polygon[k + 1]);
    }
  }
  MVS2_CHECK(!mesh.faces.empty(), path << ": OBJ file has no faces");
  if (!all_have_uv) mesh.uvs.clear();
  return mesh;
}

}  // namespace synth
}  // namespace mvs2
