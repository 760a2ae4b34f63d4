#include "fusion/fusion.h"

#include <sys/mman.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <list>
#include <map>
#include <memory>
#include <type_traits>

#include "core/depth_geometry.h"
#include "core/error.h"
#include "core/progress.h"
#include "core/thread_pool.h"

namespace mvs2 {
namespace fusion {

void FusionOptions::Check() const {
  MVS2_CHECK_GE(min_num_pixels, 1, "fusion option min_num_pixels");
  MVS2_CHECK(max_reproj_error > 0, "fusion option max_reproj_error must be positive, got " << max_reproj_error);
  MVS2_CHECK(max_depth_error > 0, "fusion option max_depth_error must be positive, got " << max_depth_error);
  MVS2_CHECK(max_normal_error > 0 && max_normal_error <= 180,
             "fusion option max_normal_error must be in (0, 180] degrees, got " << max_normal_error);
  MVS2_CHECK(min_confidence >= 0, "fusion option min_confidence must not be negative, got " << min_confidence);
  MVS2_CHECK_GE(cache_size, 0, "fusion option cache_size");
  MVS2_CHECK_GE(rows_per_block, 1, "fusion option rows_per_block");
}

namespace {

// In this VM (and many others) every fresh 4 KB page costs a slow fault: touching 100 MB takes most of a second,
// against a hundredth of that on transparent huge pages, which the kernel hands out on request (madvise mode).
// Fusion writes ~20 bytes per pixel of every loaded view and the whole cloud once, so its large arrays ask for
// them. Best effort: without huge pages this is an ordinary allocation.
constexpr size_t kHugePage = size_t{2} << 20;

// Asks for huge pages on the 2 MB-aligned part of [data, data + bytes) (memory not yet touched).
void AdviseHugePages(const void* data, size_t bytes) {
  const uintptr_t begin = (reinterpret_cast<uintptr_t>(data) + kHugePage - 1) & ~(kHugePage - 1);
  const uintptr_t end = (reinterpret_cast<uintptr_t>(data) + bytes) & ~(kHugePage - 1);
  if (end > begin) ::madvise(reinterpret_cast<void*>(begin), end - begin, MADV_HUGEPAGE);
}

template <typename T>
void AdviseHugePages(const std::vector<T>& v) {
  AdviseHugePages(v.data(), v.capacity() * sizeof(T));
}

// A fixed-size array of plain values, 2 MB-aligned on huge pages when it is large.
template <typename T>
class HugePageArray {
  static_assert(std::is_trivially_copyable_v<T>, "HugePageArray holds plain values");

 public:
  HugePageArray() = default;
  HugePageArray(size_t n, const T& fill) : size_(n) {
    if (n == 0) return;
    const size_t bytes = n * sizeof(T);
    void* p = nullptr;
    // Huge pages for the whole 2 MB blocks only: the tail stays on small pages, so memory is not rounded up.
    if (bytes >= kHugePage) {
      if (::posix_memalign(&p, kHugePage, bytes) == 0) {
        AdviseHugePages(p, bytes);
      } else {
        p = nullptr;
      }
    }
    if (p == nullptr) p = std::malloc(bytes);
    MVS2_CHECK(p != nullptr, "fusion: out of memory allocating " << bytes << " bytes");
    data_.reset(static_cast<T*>(p));
    std::uninitialized_fill_n(data_.get(), n, fill);
  }
  size_t size() const { return size_; }
  bool empty() const { return size_ == 0; }
  T* data() { return data_.get(); }
  const T* data() const { return data_.get(); }
  T& operator[](size_t i) { return data_.get()[i]; }
  const T& operator[](size_t i) const { return data_.get()[i]; }

 private:
  struct Free {
    void operator()(T* p) const { std::free(p); }
  };
  std::unique_ptr<T, Free> data_;
  size_t size_ = 0;
};

// 1 = the pixel is already in a point.
using ConsumedMask = HugePageArray<uint8_t>;

// What the checks read of one pixel, packed so that a neighbour lookup touches one cache line: the depth
// (zero where the pixel is invalid, masked out or not confident enough) and the unit camera-frame normal (zero
// when unknown).
struct PixelData {
  float depth = 0;
  float nx = 0, ny = 0, nz = 0;
};

// A view's maps in the form the checks read them, with everything derived once per load: the camera at the
// depth map's size, the pose, the packed pixels and the colours sampled at the map's pixels.
struct LoadedView {
  HugePageArray<PixelData> pixels;  // row-major, width * height
  HugePageArray<uint8_t> rgb;       // 3 per map pixel; empty: black
  bool has_normals = false;
  Eigen::Matrix3d R;  // world to camera
  Eigen::Vector3d t;
  int width = 0;
  int height = 0;
  double fx = 1, fy = 1, cx = 0, cy = 0;

  const PixelData& at(int pixel) const { return pixels[pixel]; }
  // Camera-frame point of map pixel `pixel` at depth d (core/depth_geometry.h's convention).
  Eigen::Vector3d PointAt(int pixel, double d) const {
    const int row = pixel / width, col = pixel % width;
    return {(col + kMapPixelOffset - cx) / fx * d, (row + kMapPixelOffset - cy) / fy * d, d};
  }
  Eigen::Vector3d NormalAt(int pixel) const {
    const PixelData& p = pixels[pixel];
    return {p.nx, p.ny, p.nz};
  }
  Eigen::Vector3d ColorAt(int pixel) const {
    if (rgb.empty()) return Eigen::Vector3d::Zero();
    const uint8_t* c = &rgb[static_cast<size_t>(pixel) * 3];
    return {static_cast<double>(c[0]), static_cast<double>(c[1]), static_cast<double>(c[2])};
  }
};

// The value of an image-sized (or map-sized) 8-bit image at the depth map pixel (row, col).
template <int C>
const uint8_t* SampleAtMapPixel(const Image8<C>& image, int row, int col, int map_width, int map_height) {
  int r = row, c = col;
  if (image.width() != map_width || image.height() != map_height) {
    c = std::min(image.width() - 1, static_cast<int>((col + 0.5) * image.width() / map_width));
    r = std::min(image.height() - 1, static_cast<int>((row + 0.5) * image.height() / map_height));
  }
  return image.pixel(r, c);
}

// Checks a loader's maps and packs what the fusion needs from them; the loader's maps are freed on return.
std::unique_ptr<LoadedView> Prepare(const View& view, ViewMaps maps, const FusionOptions& options) {
  auto loaded = std::make_unique<LoadedView>();
  const ViewMaps& m = maps;
  MVS2_CHECK(!m.depth.empty(), "image '" << view.name << "': no depth map to fuse");
  const int width = m.depth.width(), height = m.depth.height();
  auto check_size = [&](int w, int h, const char* what) {
    MVS2_CHECK(w == width && h == height, "image '" << view.name << "': " << what << " is " << w << "x" << h
                                                    << " but the depth map is " << width << "x" << height);
  };
  if (!m.normals.empty()) check_size(m.normals.width(), m.normals.height(), "the normal map");
  if (!m.confidence.empty()) check_size(m.confidence.width(), m.confidence.height(), "the confidence map");
  MVS2_CHECK(options.min_confidence <= 0 || !m.confidence.empty(),
             "image '" << view.name << "': min_confidence is set but there is no confidence map");
  loaded->width = width;
  loaded->height = height;
  loaded->has_normals = !m.normals.empty();
  const size_t num_pixels = static_cast<size_t>(width) * height;
  loaded->pixels = HugePageArray<PixelData>(num_pixels, PixelData());
  const float* depth = m.depth.data().data();
  const float* normals = m.normals.empty() ? nullptr : m.normals.data().data();
  const bool same_size_mask = !m.mask.empty() && m.mask.width() == width && m.mask.height() == height;
  for (int r = 0; r < height; ++r) {
    for (int c = 0; c < width; ++c) {
      const size_t i = static_cast<size_t>(r) * width + c;
      PixelData& p = loaded->pixels[i];
      float d = depth[i];
      if (!(d > 0.0f)) d = 0;
      if (d > 0 && !m.mask.empty()) {
        const uint8_t allowed = same_size_mask ? m.mask.data()[i] : *SampleAtMapPixel(m.mask, r, c, width, height);
        if (allowed == 0) d = 0;
      }
      if (d > 0 && options.min_confidence > 0 && m.confidence.data()[i] < options.min_confidence) d = 0;
      p.depth = d;
      if (normals != nullptr) {
        // Unit normals once here, so the checks compare them with a dot product.
        const Eigen::Vector3f n(normals[i], normals[num_pixels + i], normals[2 * num_pixels + i]);
        const float norm = n.norm();
        const Eigen::Vector3f unit = norm > 0 ? Eigen::Vector3f(n / norm) : n;
        p.nx = unit.x();
        p.ny = unit.y();
        p.nz = unit.z();
      }
    }
  }
  if (!m.image.empty()) {
    loaded->rgb = HugePageArray<uint8_t>(num_pixels * 3, 0);
    if (m.image.width() == width && m.image.height() == height) {
      std::copy(m.image.data().begin(), m.image.data().end(), loaded->rgb.data());
    } else {
      for (int r = 0; r < height; ++r)
        for (int c = 0; c < width; ++c) {
          const uint8_t* rgb = SampleAtMapPixel(m.image, r, c, width, height);
          std::copy(rgb, rgb + 3, &loaded->rgb[(static_cast<size_t>(r) * width + c) * 3]);
        }
    }
  }
  const Camera camera = CameraForMap(view.camera, width, height);
  loaded->fx = camera.fx();
  loaded->fy = camera.fy();
  loaded->cx = camera.cx();
  loaded->cy = camera.cy();
  loaded->R = view.pose.R();
  loaded->t = view.pose.t;
  return loaded;
}

// Loads views on demand (in parallel on the pool) and keeps at most `capacity` of them, least recently used
// evicted, plus the consumed-pixel masks of every view, which outlive the maps.
class ViewCache {
 public:
  ViewCache(const ViewSet& views, const MapLoader& loader, const FusionOptions& options, ThreadPool* pool)
      : views_(views), loader_(loader), options_(options), pool_(pool), consumed_(views.size()) {}

  // Makes all of `indices` resident and returns them in the same order.
  std::vector<const LoadedView*> Acquire(const std::vector<int>& indices, size_t capacity, FusionStats* stats) {
    std::vector<int> missing;
    for (int index : indices) {
      lru_.remove(index);
      lru_.push_front(index);
      if (!resident_.count(index)) missing.push_back(index);
    }
    // Evict before loading, so memory stays within the capacity.
    while (resident_.size() + missing.size() > capacity) {
      auto victim = std::find_if(lru_.rbegin(), lru_.rend(), [&](int v) {
        return resident_.count(v) && std::find(indices.begin(), indices.end(), v) == indices.end();
      });
      if (victim == lru_.rend()) break;
      resident_.erase(*victim);
      lru_.erase(std::next(victim).base());
    }
    std::vector<std::unique_ptr<LoadedView>> loaded(missing.size());
    pool_->ParallelFor(missing.size(), [&](size_t k, int) {
      loaded[k] = Prepare(views_[missing[k]], loader_(missing[k]), options_);
    });
    for (size_t k = 0; k < missing.size(); ++k) {
      const int index = missing[k];
      const size_t pixels = static_cast<size_t>(loaded[k]->width) * loaded[k]->height;
      ConsumedMask& consumed = consumed_[index];
      if (consumed.empty()) consumed = ConsumedMask(pixels, 0);
      MVS2_CHECK_EQ(consumed.size(), pixels, "image '" << views_[index].name << "': the depth map changed size");
      resident_[index] = std::move(loaded[k]);
    }
    stats->num_map_loads += missing.size();
    stats->max_cached_views = std::max(stats->max_cached_views, resident_.size());
    std::vector<const LoadedView*> out;
    for (int index : indices) out.push_back(resident_.at(index).get());
    return out;
  }

  ConsumedMask& consumed(int index) { return consumed_[index]; }

 private:
  const ViewSet& views_;
  const MapLoader& loader_;
  const FusionOptions& options_;
  ThreadPool* pool_;
  std::map<int, std::unique_ptr<LoadedView>> resident_;
  std::list<int> lru_;
  std::vector<ConsumedMask> consumed_;
};

// Reference camera to neighbour camera, x_nb = R x_ref + t, and the same map in pixels, precomputed once per
// pair: a reference pixel (u, v) at depth d lands at d * H [u v 1] + e in the neighbour's homogeneous pixel
// coordinates, and a neighbour pixel (u', v') at depth d' back at d' * B [u' v' 1] - b in the reference's.
struct PairTransform {
  Eigen::Matrix3d R, Rt;  // Rt = R^T, evaluated once (and used alike wherever normals are summed)
  Eigen::Vector3d t;
  Eigen::Matrix3d H, B;
  Eigen::Vector3d e, b;
};

PairTransform MakePairTransform(const LoadedView& ref, const LoadedView& nb) {
  PairTransform T;
  T.R = nb.R * ref.R.transpose();
  T.t = nb.t - T.R * ref.t;
  T.Rt = T.R.transpose();
  Eigen::Matrix3d K_ref, K_nb;
  K_ref << ref.fx, 0, ref.cx, 0, ref.fy, ref.cy, 0, 0, 1;
  K_nb << nb.fx, 0, nb.cx, 0, nb.fy, nb.cy, 0, 0, 1;
  T.H = K_nb * T.R * K_ref.inverse();
  T.e = K_nb * T.t;
  T.B = K_ref * T.R.transpose() * K_nb.inverse();
  T.b = K_ref * T.R.transpose() * T.t;
  return T;
}

// K_ref times the reference-frame point of the neighbour pixel `pixel` at depth dj (see PairTransform).
Eigen::Vector3d BackToReference(const PairTransform& T, const LoadedView& nb, int pixel, double dj) {
  const int r = pixel / nb.width, c = pixel % nb.width;
  return dj * (T.B * Eigen::Vector3d(c + kMapPixelOffset, r + kMapPixelOffset, 1.0)) - T.b;
}

// The reference-frame point of BackToReference's q, whose projection (qu, qv) = (q.x, q.y) / q.z is known.
Eigen::Vector3d ReferencePoint(const LoadedView& ref, const Eigen::Vector3d& q, double qu, double qv) {
  return {(qu - ref.cx) / ref.fx * q.z(), (qv - ref.cy) / ref.fy * q.z(), q.z()};
}

// One neighbour pixel that agrees with a reference pixel: its position in the reference's neighbour list
// and its pixel index (row * width + col) there.
struct Member {
  int slot = 0;
  int pixel = 0;
};

// A reference pixel with enough agreeing neighbours, and its point computed as if every member is still
// free when it is committed (the usual case; otherwise the commit recomputes it).
struct Candidate {
  int col = 0;
  int first_member = 0;  // range in the row's member list
  int num_members = 0;
  Eigen::Vector3f xyz;  // world frame
  Eigen::Vector3f normal;
  Rgb8 rgb;
};

struct RowCandidates {
  std::vector<Candidate> candidates;
  std::vector<Member> members;
  size_t num_valid = 0;
  void Clear() {
    candidates.clear();
    members.clear();
    num_valid = 0;
  }
};

// The candidate's point from sums over the reference pixel and its members (reference camera frame).
void FinishCandidate(const LoadedView& ref, const Eigen::Vector3d& xyz_sum, const Eigen::Vector3d& normal_sum,
                     const Eigen::Vector3d& rgb_sum, int count, Candidate* c) {
  c->xyz = (ref.R.transpose() * (xyz_sum / count - ref.t)).cast<float>();
  const double normal_norm = normal_sum.norm();
  c->normal = normal_norm > 0 ? Eigen::Vector3f((ref.R.transpose() * (normal_sum / normal_norm)).cast<float>())
                              : Eigen::Vector3f::Zero();
  for (int ch = 0; ch < 3; ++ch) {
    c->rgb[ch] = static_cast<uint8_t>(std::lround(std::clamp(rgb_sum[ch] / count, 0.0, 255.0)));
  }
}

// The mean position, normal and colour of the reference pixel and the given members (those not yet consumed
// when `skip_consumed` is given), in world coordinates, into the candidate; returns how many pixels it used.
int MeanPoint(const LoadedView& ref, int row, const std::vector<const LoadedView*>& loaded,
              const std::vector<PairTransform>& transforms, const Member* members, int num_members,
              const std::vector<ConsumedMask*>* skip_consumed, Candidate* c) {
  const int ref_pixel = row * ref.width + c->col;
  Eigen::Vector3d xyz = ref.PointAt(ref_pixel, ref.at(ref_pixel).depth);
  Eigen::Vector3d normal = ref.NormalAt(ref_pixel);
  Eigen::Vector3d rgb = ref.ColorAt(ref_pixel);
  int count = 1;
  for (int m = 0; m < num_members; ++m) {
    const Member& member = members[m];
    if (skip_consumed != nullptr && (*(*skip_consumed)[member.slot])[member.pixel]) continue;
    const LoadedView& nb = *loaded[member.slot];
    const PairTransform& T = transforms[member.slot];
    // The same arithmetic as CheckRow, so the result does not depend on which of the two computed it.
    const Eigen::Vector3d q = BackToReference(T, nb, member.pixel, nb.at(member.pixel).depth);
    const double inv_qz = 1.0 / q.z();
    xyz += ReferencePoint(ref, q, q.x() * inv_qz, q.y() * inv_qz);
    const Eigen::Vector3d nj = nb.NormalAt(member.pixel);
    if (nj.squaredNorm() > 0) normal += T.Rt * nj;
    rgb += nb.ColorAt(member.pixel);
    ++count;
  }
  FinishCandidate(ref, xyz, normal, rgb, count, c);
  return count;
}

// Per-thread scratch of CheckRow: the row's pixels still to fuse and what their neighbours agreed on so far.
struct RowScratch {
  std::vector<int> cols;
  std::vector<Eigen::Vector3d> xyz_sum, normal_sum, rgb_sum;  // reference camera frame
  std::vector<int> num_members;
  std::vector<Member> members;  // cols.size() x (number of slots)
};

// The checks of one reference row against every neighbour: read-only on the maps and the consumed masks.
// Neighbour by neighbour over the whole row, so each neighbour's map is walked along one line while it is in
// cache (pixel by pixel over all neighbours, the loads of 15+ maps thrash it). The agreeing points are summed
// on the way, in slot order as MeanPoint does (the reprojection test computes them in the reference frame
// anyway), so a candidate whose members are all still free at commit time needs no second pass.
void CheckRow(int row, const std::vector<const LoadedView*>& loaded, const std::vector<PairTransform>& transforms,
              const std::vector<ConsumedMask*>& consumed, const FusionOptions& options, double cos_max_normal,
              double max_reproj_sq, RowScratch* scratch, RowCandidates* out) {
  const LoadedView& ref = *loaded[0];
  const ConsumedMask& ref_consumed = *consumed[0];
  const double ref_v = row + kMapPixelOffset;
  // The nearest map pixel of a projection (u, v) is floor(u + 0.5 - offset): truncation once known >= 0.
  constexpr double kRound = 0.5 - kMapPixelOffset;
  const double max_depth_error = options.max_depth_error;
  const size_t num_slots = loaded.size();

  RowScratch& w = *scratch;
  w.cols.clear();
  for (int col = 0; col < ref.width; ++col) {
    const int ref_pixel = row * ref.width + col;
    if (!(ref.at(ref_pixel).depth > 0)) continue;
    ++out->num_valid;
    if (!ref_consumed[ref_pixel]) w.cols.push_back(col);
  }
  const size_t n = w.cols.size();
  w.xyz_sum.resize(n);
  w.normal_sum.resize(n);
  w.rgb_sum.resize(n);
  w.num_members.assign(n, 0);
  w.members.resize(n * num_slots);
  for (size_t a = 0; a < n; ++a) {
    const int ref_pixel = row * ref.width + w.cols[a];
    w.xyz_sum[a] = ref.PointAt(ref_pixel, ref.at(ref_pixel).depth);
    w.normal_sum[a] = ref.NormalAt(ref_pixel);
    w.rgb_sum[a] = ref.ColorAt(ref_pixel);
  }

  for (size_t s = 1; s < num_slots; ++s) {
    const LoadedView& nb = *loaded[s];
    const PairTransform& T = transforms[s];
    const ConsumedMask& nb_consumed = *consumed[s];
    const Eigen::Vector3d row_part = T.H.col(1) * ref_v + T.H.col(2);
    for (size_t a = 0; a < n; ++a) {
      const int col = w.cols[a];
      const int ref_pixel = row * ref.width + col;
      const PixelData& rp = ref.at(ref_pixel);
      const double d = rp.depth;
      const double ref_u = col + kMapPixelOffset;
      const Eigen::Vector3d p = d * (T.H.col(0) * ref_u + row_part) + T.e;
      if (p.z() <= 0) continue;
      const double inv_z = 1.0 / p.z();
      const double uf = p.x() * inv_z + kRound, vf = p.y() * inv_z + kRound;
      if (!(uf >= 0 && vf >= 0 && uf < nb.width && vf < nb.height)) continue;
      const int c = static_cast<int>(uf), r = static_cast<int>(vf);
      const int pixel = r * nb.width + c;
      const PixelData& np = nb.at(pixel);
      const double dj = np.depth;
      if (!(dj > 0) || std::abs(p.z() - dj) > max_depth_error * dj) continue;
      if (nb_consumed[pixel]) continue;
      // The neighbour's own point, back in the reference view, must land near the reference pixel.
      const Eigen::Vector3d q = BackToReference(T, nb, pixel, dj);
      if (q.z() <= 0) continue;
      const double inv_qz = 1.0 / q.z();
      const double qu = q.x() * inv_qz, qv = q.y() * inv_qz;
      const double du = qu - ref_u, dv = qv - ref_v;
      if (du * du + dv * dv > max_reproj_sq) continue;
      const Eigen::Vector3d nj(np.nx, np.ny, np.nz);
      const bool has_nj = nb.has_normals && nj.squaredNorm() > 0;
      if (has_nj) {
        const Eigen::Vector3d ref_normal(rp.nx, rp.ny, rp.nz);
        if (ref_normal.squaredNorm() > 0 && (T.R * ref_normal).dot(nj) < cos_max_normal) continue;
      }
      w.members[a * num_slots + w.num_members[a]++] = {static_cast<int>(s), pixel};
      w.xyz_sum[a] += ReferencePoint(ref, q, qu, qv);
      if (has_nj) w.normal_sum[a] += T.Rt * nj;
      w.rgb_sum[a] += nb.ColorAt(pixel);
    }
  }

  for (size_t a = 0; a < n; ++a) {
    const int count = 1 + w.num_members[a];
    if (count < options.min_num_pixels) continue;
    Candidate candidate;
    candidate.col = w.cols[a];
    candidate.first_member = static_cast<int>(out->members.size());
    candidate.num_members = w.num_members[a];
    out->members.insert(out->members.end(), w.members.begin() + a * num_slots,
                        w.members.begin() + a * num_slots + w.num_members[a]);
    FinishCandidate(ref, w.xyz_sum[a], w.normal_sum[a], w.rgb_sum[a], count, &candidate);
    out->candidates.push_back(candidate);
  }
}

}  // namespace

PointCloud FuseDepthMaps(const ViewSet& views, const MapLoader& loader, const FusionOptions& options,
                         FusionStats* stats_out) {
  options.Check();
  const auto start = std::chrono::steady_clock::now();
  FusionStats stats;
  size_t total_pixels = 0;
  for (const View& view : views) {
    MVS2_CHECK(view.camera.IsPinholeFamily(), "image '" << view.name << "': fusion needs undistorted (PINHOLE) "
                                                        << "cameras, got " << view.camera.model_info().name);
    for (size_t k = 0; k < view.neighbors.size(); ++k) {
      const int n = view.neighbors[k];
      MVS2_CHECK(n >= 0 && n < static_cast<int>(views.size()) && &views[n] != &view,
                 "image '" << view.name << "': invalid neighbour index " << n);
      MVS2_CHECK(std::find(view.neighbors.begin(), view.neighbors.begin() + k, n) == view.neighbors.begin() + k,
                 "image '" << view.name << "': neighbour '" << views[n].name << "' listed twice");
    }
    total_pixels += static_cast<size_t>(view.camera.width()) * view.camera.height();
  }
  const double cos_max_normal = std::cos(options.max_normal_error * M_PI / 180.0);
  const double max_reproj_sq = options.max_reproj_error * options.max_reproj_error;

  std::vector<std::vector<int>> neighbor_lists(views.size());
  size_t largest = 0;
  for (size_t i = 0; i < views.size(); ++i) {
    std::vector<int>& list = neighbor_lists[i];
    list = views[i].neighbors;
    if (list.empty()) {
      for (size_t j = 0; j < views.size(); ++j)
        if (j != i) list.push_back(static_cast<int>(j));
    }
    largest = std::max(largest, list.size());
  }
  const size_t capacity = options.cache_size > 0 ? static_cast<size_t>(options.cache_size) : largest + 1;

  ThreadPool pool(options.num_threads);
  ViewCache cache(views, loader, options, &pool);
  PointCloud cloud;
  // Every point consumes at least min_num_pixels pixels, each pixel at most once: with the cameras' pixel
  // counts (maps are at most that large in practice) this bounds the cloud. Reserved pages that are never
  // written cost nothing, while growing by copying touches every page twice; the cap keeps the reservation
  // modest for very large scenes, which then grow as usual.
  constexpr size_t kMaxReservedPoints = size_t{1} << 24;
  cloud.Reserve(std::min(total_pixels / options.min_num_pixels, kMaxReservedPoints),
                std::min(total_pixels, 4 * kMaxReservedPoints));
  AdviseHugePages(cloud.xyz);
  AdviseHugePages(cloud.normal);
  AdviseHugePages(cloud.rgb);
  AdviseHugePages(cloud.visibility);
  AdviseHugePages(cloud.visibility_offsets);
  std::vector<RowCandidates> rows(options.rows_per_block);
  std::vector<RowScratch> scratch(pool.NumThreads());
  std::vector<uint32_t> point_views;
  Progress progress("fusion", views.size());

  for (size_t i = 0; i < views.size(); ++i) {
    std::vector<int> needed = {static_cast<int>(i)};
    needed.insert(needed.end(), neighbor_lists[i].begin(), neighbor_lists[i].end());
    auto phase_start = std::chrono::steady_clock::now();
    auto phase_end = [&phase_start](double* seconds) {
      const auto now = std::chrono::steady_clock::now();
      *seconds += std::chrono::duration<double>(now - phase_start).count();
      phase_start = now;
    };
    const std::vector<const LoadedView*> loaded = cache.Acquire(needed, std::max(capacity, needed.size()), &stats);
    phase_end(&stats.load_seconds);
    const LoadedView& ref = *loaded[0];
    std::vector<ConsumedMask*> consumed;
    for (int index : needed) consumed.push_back(&cache.consumed(index));
    std::vector<PairTransform> transforms(loaded.size());
    for (size_t s = 1; s < loaded.size(); ++s) transforms[s] = MakePairTransform(ref, *loaded[s]);

    for (int row0 = 0; row0 < ref.height; row0 += options.rows_per_block) {
      const int num_rows = std::min(ref.height, row0 + options.rows_per_block) - row0;
      pool.ParallelFor(num_rows, [&](size_t k, int thread_id) {
        rows[k].Clear();
        CheckRow(row0 + static_cast<int>(k), loaded, transforms, consumed, options, cos_max_normal, max_reproj_sq,
                 &scratch[thread_id], &rows[k]);
      });
      phase_end(&stats.check_seconds);
      // Commit in pixel order: a neighbour pixel taken by an earlier point of this view is not used twice.
      for (int k = 0; k < num_rows; ++k) {
        stats.num_valid_pixels += rows[k].num_valid;
        const int row = row0 + k;
        for (Candidate& candidate : rows[k].candidates) {
          const Member* members = &rows[k].members[candidate.first_member];
          int count = 1 + candidate.num_members;
          bool all_free = true;
          for (int m = 0; m < candidate.num_members && all_free; ++m) {
            all_free = !(*consumed[members[m].slot])[members[m].pixel];
          }
          if (!all_free) {
            count = MeanPoint(ref, row, loaded, transforms, members, candidate.num_members, &consumed, &candidate);
            if (count < options.min_num_pixels) continue;
          }
          point_views.clear();
          point_views.push_back(static_cast<uint32_t>(i));
          for (int m = 0; m < candidate.num_members; ++m) {
            uint8_t& taken = (*consumed[members[m].slot])[members[m].pixel];
            if (taken) continue;
            taken = 1;
            point_views.push_back(static_cast<uint32_t>(needed[members[m].slot]));
          }
          (*consumed[0])[static_cast<size_t>(row) * ref.width + candidate.col] = 1;
          stats.num_fused_pixels += count;
          if (!options.bounding_box.isEmpty() && !options.bounding_box.contains(candidate.xyz.cast<double>())) {
            continue;
          }
          std::sort(point_views.begin(), point_views.end());
          cloud.Add(candidate.xyz, candidate.normal, candidate.rgb, point_views.data(), point_views.size());
        }
      }
      phase_end(&stats.commit_seconds);
    }
    ++stats.num_views;
    progress.Step(views[i].name + " (" + std::to_string(cloud.size()) + " points)");
  }

  stats.num_points = cloud.size();
  stats.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (stats_out != nullptr) *stats_out = stats;
  return cloud;
}

}  // namespace fusion
}  // namespace mvs2
