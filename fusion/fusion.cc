#include "fusion/fusion.h"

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
#include "fusion/huge_pages.h"

namespace mvs2 {
namespace fusion {

void FusionOptions::Check() const {
  MVS2_CHECK_GE(min_num_pixels, 1, "fusion option min_num_pixels");
  MVS2_CHECK(max_reproj_error > 0, "fusion option max_reproj_error must be positive, got " << max_reproj_error);
  MVS2_CHECK(max_depth_error > 0, "fusion option max_depth_error must be positive, got " << max_depth_error);
  MVS2_CHECK(max_normal_error > 0 && max_normal_error <= 180,
             "fusion option max_normal_error must be in (0, 180] degrees, got " << max_normal_error);
  MVS2_CHECK(min_confidence >= 0, "fusion option min_confidence must not be negative, got " << min_confidence);
  MVS2_CHECK(two_view_min_confidence >= 0,
             "fusion option two_view_min_confidence must not be negative, got " << two_view_min_confidence);
  MVS2_CHECK(skip_clipped_margin >= 0 && skip_clipped_margin < 128,
             "fusion option skip_clipped_margin must be in [0, 128) grey levels, got " << skip_clipped_margin);
  MVS2_CHECK(skip_flat_std >= 0, "fusion option skip_flat_std must not be negative, got " << skip_flat_std);
  MVS2_CHECK_GE(cache_size, 0, "fusion option cache_size");
  MVS2_CHECK_GE(rows_per_block, 1, "fusion option rows_per_block");
  if (tile.active) {
    MVS2_CHECK((tile.core_min.array() < tile.core_max.array()).all(),
               "fusion tile: empty core [" << tile.core_min.transpose() << "] - [" << tile.core_max.transpose() << "]");
    MVS2_CHECK((tile.region_min.array() <= tile.core_min.array()).all() &&
                   (tile.region_max.array() >= tile.core_max.array()).all(),
               "fusion tile: the region does not contain the core");
  }
}

namespace {

// Which pixels of a view are already in a point. The commit of one block of rows runs while the pool checks
// the next block, so the checks read the masks as the commit writes them: every access is a relaxed atomic
// (a plain byte load or store on x86). What a check reads only decides how many pixels it pre-filters; the
// commit decides, in pixel order, from the masks as they are then, so the result does not depend on timing.
class ConsumedMask {
 public:
  ConsumedMask() = default;
  // `bits` is zeroed memory of BytesFor(n) bytes that outlives the mask. One bit per pixel: the masks of every
  // view stay in memory for the whole fusion (38 KB per view at 640x480, 3 MB at 24 MP).
  ConsumedMask(uint8_t* bits, size_t n) : bits_(bits), size_(n) {}
  static size_t BytesFor(size_t n) { return (n + 7) / 8; }
  bool empty() const { return size_ == 0; }
  size_t size() const { return size_; }
  bool test(size_t i) const { return (__atomic_load_n(&bits_[i >> 3], __ATOMIC_RELAXED) >> (i & 7)) & 1; }
  // Only the commit writes, from one thread, so a load and a store set the bit without losing another's.
  void set(size_t i) {
    const uint8_t byte = __atomic_load_n(&bits_[i >> 3], __ATOMIC_RELAXED);
    __atomic_store_n(&bits_[i >> 3], static_cast<uint8_t>(byte | (1u << (i & 7))), __ATOMIC_RELAXED);
  }
  const void* address(size_t i) const { return &bits_[i >> 3]; }  // for prefetching

 private:
  uint8_t* bits_ = nullptr;
  size_t size_ = 0;
};

// What the checks read of one pixel, packed so that a neighbour lookup touches one cache line: the depth
// (zero where the pixel is invalid, masked out or not confident enough), the unit camera-frame normal in
// 1/32767 steps (zero when unknown; the quantisation is 0.002 degrees, against a 10 degree test) and the colour
// sampled at the map's pixel (black without an image). All zero bytes are the empty pixel, as a ZeroedArray
// starts.
struct PixelData {
  float depth = 0;
  int16_t normal[3] = {0, 0, 0};
  uint8_t rgb[3] = {0, 0, 0};
  uint8_t confident = 0;  // confidence >= two_view_min_confidence (FusionOptions)
};
static_assert(sizeof(PixelData) == 16, "one neighbour lookup reads 16 bytes");
constexpr double kNormalScale = 32767.0;

// A view's maps in the form the checks read them, with everything derived once per load: the camera at the
// depth map's size, the pose and the packed pixels.
struct LoadedView {
  ZeroedArray<PixelData> pixels;  // row-major, width * height
  bool has_normals = false;
  Eigen::Matrix3d R;  // world to camera
  Eigen::Vector3d t;
  Eigen::Matrix3d R_inverse;  // camera to world: x = R_inverse x_cam + center
  Eigen::Vector3d center;
  int width = 0;
  int height = 0;
  double fx = 1, fy = 1, cx = 0, cy = 0;

  const PixelData& at(int pixel) const { return pixels[pixel]; }
  // Camera-frame point of map pixel `pixel` at depth d (core/depth_geometry.h's convention).
  Eigen::Vector3d PointAt(int pixel, double d) const {
    const int row = pixel / width, col = pixel % width;
    return {(col + kMapPixelOffset - cx) / fx * d, (row + kMapPixelOffset - cy) / fy * d, d};
  }
  static Eigen::Vector3d NormalOf(const PixelData& p) {
    return Eigen::Vector3d(p.normal[0], p.normal[1], p.normal[2]) / kNormalScale;
  }
  Eigen::Vector3d NormalAt(int pixel) const { return NormalOf(pixels[pixel]); }
  Eigen::Vector3d ColorAt(int pixel) const {
    const uint8_t* c = pixels[pixel].rgb;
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

// Which map pixels lie where the image is flat and clipped (FusionOptions::skip_clipped_margin, skip_flat_std):
// grey values sampled at the map's pixels, 5 x 5 box mean and variance from integral images.
std::vector<uint8_t> FlatClippedPixels(const RgbImage& image, int width, int height, const FusionOptions& options) {
  const size_t n = static_cast<size_t>(width) * height;
  std::vector<uint8_t> flat(n, 0);
  if (image.empty() || !(options.skip_clipped_margin > 0) || !(options.skip_flat_std > 0)) return flat;
  const int stride = width + 1;
  std::vector<double> sum(static_cast<size_t>(stride) * (height + 1), 0.0), sum2(sum.size(), 0.0);
  for (int r = 0; r < height; ++r) {
    double row_sum = 0, row_sum2 = 0;
    for (int c = 0; c < width; ++c) {
      const uint8_t* rgb = SampleAtMapPixel(image, r, c, width, height);
      const double g = (rgb[0] + rgb[1] + rgb[2]) / 3.0;
      row_sum += g;
      row_sum2 += g * g;
      sum[(r + 1) * stride + c + 1] = sum[r * stride + c + 1] + row_sum;
      sum2[(r + 1) * stride + c + 1] = sum2[r * stride + c + 1] + row_sum2;
    }
  }
  constexpr int kRadius = 2;
  const double lo = options.skip_clipped_margin, hi = 255.0 - options.skip_clipped_margin;
  const double max_var = options.skip_flat_std * options.skip_flat_std;
  for (int r = 0; r < height; ++r) {
    const int r0 = std::max(0, r - kRadius), r1 = std::min(height, r + kRadius + 1);
    for (int c = 0; c < width; ++c) {
      const int c0 = std::max(0, c - kRadius), c1 = std::min(width, c + kRadius + 1);
      auto box = [&](const std::vector<double>& s) {
        return s[r1 * stride + c1] - s[r0 * stride + c1] - s[r1 * stride + c0] + s[r0 * stride + c0];
      };
      const double count = static_cast<double>((r1 - r0) * (c1 - c0));
      const double mean = box(sum) / count;
      if (mean > lo && mean < hi) continue;
      if (box(sum2) / count - mean * mean <= max_var) flat[static_cast<size_t>(r) * width + c] = 1;
    }
  }
  return flat;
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
  loaded->pixels = ZeroedArray<PixelData>(num_pixels);
  const float* depth = m.depth.data().data();
  const float* normals = m.normals.empty() ? nullptr : m.normals.data().data();
  const bool same_size_mask = !m.mask.empty() && m.mask.width() == width && m.mask.height() == height;
  const bool same_size_image = !m.image.empty() && m.image.width() == width && m.image.height() == height;
  const std::vector<uint8_t> flat_clipped = FlatClippedPixels(m.image, width, height, options);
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
      p.confident = d > 0 && options.two_view_min_confidence > 0 && !m.confidence.empty() &&
                    m.confidence.data()[i] >= options.two_view_min_confidence;
      if (flat_clipped[i]) d = 0;
      p.depth = d;
      if (normals != nullptr) {
        // Unit normals once here, so the checks compare them with a dot product.
        const Eigen::Vector3f n(normals[i], normals[num_pixels + i], normals[2 * num_pixels + i]);
        const float norm = n.norm();
        const Eigen::Vector3f unit = norm > 0 ? Eigen::Vector3f(n / norm) : n;
        for (int k = 0; k < 3; ++k) {
          const float scaled = unit[k] * static_cast<float>(kNormalScale);  // in [-32767, 32767]
          p.normal[k] = static_cast<int16_t>(scaled >= 0 ? scaled + 0.5f : scaled - 0.5f);  // (lround is a slow call)
        }
      }
      if (!m.image.empty()) {
        const uint8_t* rgb = same_size_image ? &m.image.data()[i * 3] : SampleAtMapPixel(m.image, r, c, width, height);
        std::copy(rgb, rgb + 3, p.rgb);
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
  loaded->R_inverse = loaded->R.transpose();
  loaded->center = -(loaded->R_inverse * loaded->t);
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
      if (consumed.empty()) consumed = ConsumedMask(mask_memory_.Allocate(ConsumedMask::BytesFor(pixels)), pixels);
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
  // The masks' bits, on huge pages: a mask per view on its own 4 KB pages costs a first-touch fault per page
  // (fusion/huge_pages.h).
  ZeroedArena mask_memory_;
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

// One neighbour pixel that agrees with a reference pixel: its position in the reference's neighbour list, its
// pixel index (row * width + col) there, and its contribution to the point (reference camera frame), so that a
// commit which finds some members taken sums the others without reading the neighbours' maps again (those
// reads missed the cache).
struct Member {
  int slot = 0;
  int pixel = 0;
  Eigen::Vector3f xyz;
  Eigen::Vector3f normal;  // zero when the neighbour has none
  Rgb8 rgb;
};

// A reference pixel with enough agreeing neighbours, and its point computed as if every member is still
// free when it is committed (the usual case; otherwise the commit recomputes it).
struct Candidate {
  int col = 0;
  int first_member = 0;  // range in the row's member list
  int num_members = 0;
  int required = 0;     // agreeing views it needs, the reference included (RequiredViews)
  bool two_view = false;  // kept because two confident views agree (two_view_min_confidence)
  bool own = true;      // its reference pixel lies in the tile's core (always, untiled): output, not only consumed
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

// The mean position, normal and colour of the reference pixel and its members (those not yet consumed when
// `consumed` is given), in world coordinates, into the candidate; returns how many pixels it used. CheckRow and
// the commit both compute points here, from the same stored members, so a point does not depend on which of
// the two computed it.
int MeanPoint(const LoadedView& ref, int row, const Member* members, int num_members,
              const std::vector<ConsumedMask*>* consumed, Candidate* c) {
  const int ref_pixel = row * ref.width + c->col;
  Eigen::Vector3d xyz = ref.PointAt(ref_pixel, ref.at(ref_pixel).depth);
  Eigen::Vector3d normal = ref.NormalAt(ref_pixel);
  Eigen::Vector3d rgb = ref.ColorAt(ref_pixel);
  int count = 1;
  for (int m = 0; m < num_members; ++m) {
    const Member& member = members[m];
    if (consumed != nullptr && (*consumed)[member.slot]->test(member.pixel)) continue;
    xyz += member.xyz.cast<double>();
    normal += member.normal.cast<double>();
    rgb += member.rgb.cast<double>();
    ++count;
  }
  FinishCandidate(ref, xyz, normal, rgb, count, c);
  return count;
}

// The neighbour's map pixel (row * width + col) nearest to where a point lands, given as the homogeneous
// neighbour-pixel coordinates p = d * H [u v 1] + e (PairTransform), or -1 when the point is behind the camera or
// outside the map. The nearest pixel of (u, v) is floor(u + 0.5 - offset): truncation once known >= 0.
inline int NeighborPixel(const LoadedView& nb, const Eigen::Vector3d& p) {
  constexpr double kRound = 0.5 - kMapPixelOffset;
  if (p.z() <= 0) return -1;
  const double inv_z = 1.0 / p.z();
  const double uf = p.x() * inv_z + kRound, vf = p.y() * inv_z + kRound;
  if (!(uf >= 0 && vf >= 0 && uf < nb.width && vf < nb.height)) return -1;
  return static_cast<int>(vf) * nb.width + static_cast<int>(uf);
}

// A neighbour's depth more than this many times max_depth_error in front of a point hides the point there: the
// neighbour cannot see it and does not raise the number of views the point needs (adaptive_min_num_pixels).
// Depths between the consistency tolerance and this margin in front count as seeing it: noise, not occlusion.
// On rendered scenes with exact and noisy maps (bench/fusion_bench.cc) 2 kept more surface than 3 or 5 at the
// same precision; on the real Middlebury rings the choice made no difference.
constexpr double kOcclusionMarginFactor = 2.0;

// The agreeing views a reference pixel needs, itself included, when `num_seeing` neighbours could see its point:
// min_num_pixels, or with adaptive_min_num_pixels as many as could see it, but never fewer than two.
int RequiredViews(const FusionOptions& options, int num_seeing) {
  if (!options.adaptive_min_num_pixels || options.min_num_pixels <= 2) return options.min_num_pixels;
  return std::min(options.min_num_pixels, std::max(2, 1 + num_seeing));
}

// How many neighbours could see the point of reference pixel (row, col): it lands inside the neighbour, in front
// of its camera, and the neighbour's depth there is missing (a filtered, unreliable depth is no reason to trust
// the point with fewer views: textureless background is the usual source of floating points), behind the point
// or within the occlusion margin in front of it.
int CountSeeingNeighbors(int row, int col, const std::vector<const LoadedView*>& loaded,
                         const std::vector<PairTransform>& transforms, const FusionOptions& options) {
  const LoadedView& ref = *loaded[0];
  const double d = ref.at(row * ref.width + col).depth;
  const double margin = kOcclusionMarginFactor * options.max_depth_error;
  int seeing = 0;
  for (size_t s = 1; s < loaded.size(); ++s) {
    const LoadedView& nb = *loaded[s];
    const Eigen::Vector3d p =
        d * (transforms[s].H * Eigen::Vector3d(col + kMapPixelOffset, row + kMapPixelOffset, 1.0)) + transforms[s].e;
    const int pixel = NeighborPixel(nb, p);
    if (pixel < 0) continue;
    const double dj = nb.at(pixel).depth;
    if (!(dj > 0) || p.z() - dj <= margin * dj) ++seeing;
  }
  return seeing;
}

// Per-thread scratch of CheckRow: the row's pixels still to fuse and what their neighbours agreed on so far.
struct RowScratch {
  std::vector<int> cols;
  std::vector<int> num_members;
  std::vector<Member> members;  // cols.size() x (number of slots)
  std::vector<double> proj_z;   // per col: depth of its point in the current neighbour
  std::vector<int> proj_pixel;  // per col: the neighbour's pixel it projects to, -1 = outside
};

// The checks of one reference row against every neighbour: read-only on the maps and the consumed masks.
// Neighbour by neighbour over the whole row, so each neighbour's map is walked along one line while it is in
// cache (pixel by pixel over all neighbours, the loads of 15+ maps thrash it). Each agreeing pixel keeps its
// point in the reference frame (the reprojection test computes it anyway), and the candidate's point is
// computed here, in parallel, so that a candidate whose members are all still free at commit time costs the
// serial commit nothing more.
void CheckRow(int row, const std::vector<const LoadedView*>& loaded, const std::vector<PairTransform>& transforms,
              const std::vector<ConsumedMask*>& consumed, const FusionOptions& options, double cos_max_normal,
              double max_reproj_sq, RowScratch* scratch, RowCandidates* out) {
  const LoadedView& ref = *loaded[0];
  const ConsumedMask& ref_consumed = *consumed[0];
  const double ref_v = row + kMapPixelOffset;
  const double max_depth_error = options.max_depth_error;
  const size_t num_slots = loaded.size();

  RowScratch& w = *scratch;
  const FusionTile& tile = options.tile;
  const auto world_point = [&](int ref_pixel) {
    return Eigen::Vector3d(ref.R_inverse * ref.PointAt(ref_pixel, ref.at(ref_pixel).depth) + ref.center);
  };
  w.cols.clear();
  for (int col = 0; col < ref.width; ++col) {
    const int ref_pixel = row * ref.width + col;
    if (!(ref.at(ref_pixel).depth > 0)) continue;
    ++out->num_valid;
    if (tile.active && !tile.InRegion(world_point(ref_pixel))) continue;  // another tile's, beyond the overlap
    if (!ref_consumed.test(ref_pixel)) w.cols.push_back(col);
  }
  const size_t n = w.cols.size();
  w.num_members.assign(n, 0);
  w.members.resize(n * num_slots);
  w.proj_z.resize(n);
  w.proj_pixel.resize(n);

  for (size_t s = 1; s < num_slots; ++s) {
    const LoadedView& nb = *loaded[s];
    const PairTransform& T = transforms[s];
    const ConsumedMask& nb_consumed = *consumed[s];
    const Eigen::Vector3d row_part = T.H.col(1) * ref_v + T.H.col(2);
    // First the projections of the whole row (arithmetic only), then the lookups in the neighbour's maps, with
    // the ones a few pixels ahead prefetched: the lookups miss the cache (15+ maps of several MB each), and
    // waiting on each in turn was half of the time of the checks.
    for (size_t a = 0; a < n; ++a) {
      const int col = w.cols[a];
      const double d = ref.at(row * ref.width + col).depth;
      const Eigen::Vector3d p = d * (T.H.col(0) * (col + kMapPixelOffset) + row_part) + T.e;
      w.proj_z[a] = p.z();
      w.proj_pixel[a] = NeighborPixel(nb, p);
    }
    constexpr size_t kPrefetchAhead = 8;
    for (size_t a = 0; a < n; ++a) {
      if (a + kPrefetchAhead < n && w.proj_pixel[a + kPrefetchAhead] >= 0) {
        __builtin_prefetch(&nb.at(w.proj_pixel[a + kPrefetchAhead]));
        __builtin_prefetch(nb_consumed.address(w.proj_pixel[a + kPrefetchAhead]));
      }
      const int pixel = w.proj_pixel[a];
      // A pixel already in a point (half of the lookups of a typical scene) is rejected before its depth is read.
      if (pixel < 0 || nb_consumed.test(pixel)) continue;
      const int col = w.cols[a];
      const int ref_pixel = row * ref.width + col;
      const PixelData& rp = ref.at(ref_pixel);
      const double ref_u = col + kMapPixelOffset;
      const double pz = w.proj_z[a];
      const PixelData& np = nb.at(pixel);
      const double dj = np.depth;
      if (!(dj > 0) || std::abs(pz - dj) > max_depth_error * dj) continue;
      // The neighbour's own point, back in the reference view, must land near the reference pixel.
      const Eigen::Vector3d q = BackToReference(T, nb, pixel, dj);
      if (q.z() <= 0) continue;
      const double inv_qz = 1.0 / q.z();
      const double qu = q.x() * inv_qz, qv = q.y() * inv_qz;
      const double du = qu - ref_u, dv = qv - ref_v;
      if (du * du + dv * dv > max_reproj_sq) continue;
      const Eigen::Vector3d nj = LoadedView::NormalOf(np);
      const bool has_nj = nb.has_normals && nj.squaredNorm() > 0;
      if (has_nj) {
        const Eigen::Vector3d ref_normal = LoadedView::NormalOf(rp);
        if (ref_normal.squaredNorm() > 0 && (T.R * ref_normal).dot(nj) < cos_max_normal) continue;
      }
      Member& member = w.members[a * num_slots + w.num_members[a]++];
      member.slot = static_cast<int>(s);
      member.pixel = pixel;
      member.xyz = ReferencePoint(ref, q, qu, qv).cast<float>();
      member.normal = has_nj ? Eigen::Vector3f((T.Rt * nj).cast<float>()) : Eigen::Vector3f::Zero();
      member.rgb = Rgb8(np.rgb[0], np.rgb[1], np.rgb[2]);
    }
  }

  for (size_t a = 0; a < n; ++a) {
    const int count = 1 + w.num_members[a];
    int required = options.min_num_pixels;
    bool two_view = false;
    if (count < required) {
      // Too few for min_num_pixels: enough for the views that could see the point? Counted from the depths
      // alone (not the consumed masks, which the commit is writing meanwhile), so the result stays independent
      // of timing; only these pixels pay for it.
      if (count < 2) continue;
      if (options.adaptive_min_num_pixels) {
        required = RequiredViews(options, CountSeeingNeighbors(row, w.cols[a], loaded, transforms, options));
      }
      if (count < required) {
        // Or two confident views that agree (FusionOptions::two_view_min_confidence).
        if (!ref.at(row * ref.width + w.cols[a]).confident) continue;
        const Member* members = &w.members[a * num_slots];
        for (int m = 0; m < w.num_members[a] && !two_view; ++m) {
          two_view = loaded[members[m].slot]->at(members[m].pixel).confident;
        }
        if (!two_view) continue;
        required = 2;
      }
    }
    Candidate candidate;
    candidate.col = w.cols[a];
    candidate.required = required;
    candidate.two_view = two_view;
    candidate.own = !tile.active || tile.InCore(world_point(row * ref.width + w.cols[a]));
    candidate.first_member = static_cast<int>(out->members.size());
    candidate.num_members = w.num_members[a];
    out->members.insert(out->members.end(), w.members.begin() + a * num_slots,
                        w.members.begin() + a * num_slots + w.num_members[a]);
    MeanPoint(ref, row, &out->members[candidate.first_member], candidate.num_members, nullptr, &candidate);
    out->candidates.push_back(candidate);
  }
}

// Commits the candidates of `num_rows` checked rows from `row0` in pixel order: a neighbour pixel taken by an
// earlier point is not used twice (the point is recomputed without it, and dropped when too few pixels remain).
void CommitBlock(size_t view_index, int row0, std::vector<RowCandidates>& rows, int num_rows,
                 const std::vector<int>& needed, const std::vector<const LoadedView*>& loaded,
                 const std::vector<ConsumedMask*>& consumed,
                 const FusionOptions& options, std::vector<uint32_t>* point_views, PointCloud* cloud,
                 std::vector<uint64_t>* keys, FusionStats* stats) {
  const LoadedView& ref = *loaded[0];
  for (int k = 0; k < num_rows; ++k) {
    stats->num_valid_pixels += rows[k].num_valid;
    const int row = row0 + k;
    std::vector<Candidate>& candidates = rows[k].candidates;
    for (size_t c = 0; c < candidates.size(); ++c) {
      // The masks of the members a few candidates ahead are read at random places: prefetched.
      constexpr size_t kPrefetchAhead = 4;
      if (c + kPrefetchAhead < candidates.size()) {
        const Candidate& ahead = candidates[c + kPrefetchAhead];
        for (int m = 0; m < ahead.num_members; ++m) {
          const Member& member = rows[k].members[ahead.first_member + m];
          __builtin_prefetch(consumed[member.slot]->address(member.pixel));
        }
      }
      Candidate& candidate = candidates[c];
      const Member* members = &rows[k].members[candidate.first_member];
      int count = 1 + candidate.num_members;
      bool all_free = true;
      for (int m = 0; m < candidate.num_members && all_free; ++m) {
        all_free = !consumed[members[m].slot]->test(members[m].pixel);
      }
      if (!all_free) {
        count = MeanPoint(ref, row, members, candidate.num_members, &consumed, &candidate);
        if (count < candidate.required) continue;
      }
      point_views->clear();
      point_views->push_back(static_cast<uint32_t>(view_index));
      for (int m = 0; m < candidate.num_members; ++m) {
        ConsumedMask& mask = *consumed[members[m].slot];
        if (mask.test(members[m].pixel)) continue;
        mask.set(members[m].pixel);
        point_views->push_back(static_cast<uint32_t>(needed[members[m].slot]));
      }
      consumed[0]->set(static_cast<size_t>(row) * ref.width + candidate.col);
      stats->num_fused_pixels += count;
      if (!candidate.own) {  // the overlap of a tile: its pixels are taken, the point is another tile's
        ++stats->num_overlap_points;
        continue;
      }
      if (!options.bounding_box.isEmpty() && !options.bounding_box.contains(candidate.xyz.cast<double>())) {
        continue;
      }
      if (candidate.two_view) ++stats->num_two_view_points;
      std::sort(point_views->begin(), point_views->end());
      cloud->Add(candidate.xyz, candidate.normal, candidate.rgb, point_views->data(), point_views->size());
      if (keys != nullptr) {
        keys->push_back((static_cast<uint64_t>(view_index) << 32) |
                        static_cast<uint64_t>(static_cast<size_t>(row) * ref.width + candidate.col));
      }
    }
  }
}

// Whether any point of the box [lo, hi] (infinite bounds allowed) can be in front of the view's camera and
// inside its image, one pixel of margin around it: false only when the box lies wholly outside one of the
// frustum's planes (conservative, never false for a box the view sees).
bool MaySeeBox(const View& view, const Eigen::Vector3d& lo, const Eigen::Vector3d& hi) {
  const Camera& camera = view.camera;
  const double fx = camera.fx(), fy = camera.fy(), cx = camera.cx(), cy = camera.cy();
  const double width = camera.width() + 1.0, height = camera.height() + 1.0;
  // Camera-frame half-spaces n . x >= 0: in front, and u = fx x / z + cx in [-1, width], v likewise.
  const Eigen::Vector3d planes[5] = {{0, 0, 1},
                                     {fx, 0, cx + 1.0},
                                     {-fx, 0, width - cx},
                                     {0, fy, cy + 1.0},
                                     {0, -fy, height - cy}};
  const Eigen::Matrix3d R = view.pose.R();
  for (const Eigen::Vector3d& n : planes) {
    // n . (R x + t) = (R^T n) . x + n . t, at its largest over the box.
    const Eigen::Vector3d a = R.transpose() * n;
    double largest = n.dot(view.pose.t);
    for (int k = 0; k < 3; ++k) {
      if (a[k] > 0) largest += a[k] * hi[k];
      if (a[k] < 0) largest += a[k] * lo[k];
    }
    if (largest < 0) return false;
  }
  return true;
}

}  // namespace

PointCloud FuseDepthMaps(const ViewSet& views, const MapLoader& loader, const FusionOptions& options,
                         FusionStats* stats_out, std::vector<uint64_t>* keys) {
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
  cloud.Reserve(std::min(total_pixels / RequiredViews(options, 0), kMaxReservedPoints),
                std::min(total_pixels, 4 * kMaxReservedPoints));
  AdviseHugePages(cloud.xyz);
  AdviseHugePages(cloud.normal);
  AdviseHugePages(cloud.rgb);
  AdviseHugePages(cloud.visibility);
  AdviseHugePages(cloud.visibility_offsets);
  std::vector<RowCandidates> rows[2] = {std::vector<RowCandidates>(options.rows_per_block),
                                       std::vector<RowCandidates>(options.rows_per_block)};
  std::vector<RowScratch> scratch(pool.NumThreads());
  std::vector<uint32_t> point_views;
  Progress progress("fusion", views.size());

  if (keys != nullptr) keys->clear();
  for (size_t i = 0; i < views.size(); ++i) {
    if (options.tile.active && !MaySeeBox(views[i], options.tile.region_min, options.tile.region_max)) {
      // None of its pixels can lie in the tile's region: not a reference here (its maps may still be loaded as
      // another view's neighbour).
      ++stats.num_views_outside_tile;
      progress.Step(views[i].name + " (outside the tile)");
      continue;
    }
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

    // Blocks of rows: the pool checks block b + 1 while this thread commits block b (ConsumedMask says why
    // the result does not depend on that overlap).
    const int rows_per_block = options.rows_per_block;
    const int num_blocks = (ref.height + rows_per_block - 1) / rows_per_block;
    auto block_rows = [&](int b) { return std::min(ref.height, (b + 1) * rows_per_block) - b * rows_per_block; };
    auto start_checks = [&](int b) {
      std::vector<RowCandidates>* out = &rows[b % 2];
      const int row0 = b * rows_per_block;
      pool.ParallelForAsync(block_rows(b), [&, out, row0](size_t k, int thread_id) {
        (*out)[k].Clear();
        CheckRow(row0 + static_cast<int>(k), loaded, transforms, consumed, options, cos_max_normal, max_reproj_sq,
                 &scratch[thread_id], &(*out)[k]);
      });
    };
    start_checks(0);
    pool.Wait();
    phase_end(&stats.check_seconds);
    for (int b = 0; b < num_blocks; ++b) {
      if (b + 1 < num_blocks) start_checks(b + 1);
      try {
        CommitBlock(i, b * rows_per_block, rows[b % 2], block_rows(b), needed, loaded, consumed, options,
                    &point_views, &cloud, keys, &stats);
      } catch (...) {
        try {
          pool.Wait();  // the checks in flight read this view's state
        } catch (...) {
        }
        throw;
      }
      phase_end(&stats.commit_seconds);
      pool.Wait();
      phase_end(&stats.check_seconds);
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
