#include "network/depth_refinement.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cstdint>
#include <cmath>
#include <functional>
#include <type_traits>
#include <vector>

#include <Eigen/Core>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include "core/depth_geometry.h"
#include "core/error.h"
#include "core/image.h"
#include "core/thread_pool.h"

namespace mvs2 {
namespace network {

void DepthRefinementOptions::Check() const {
  MVS2_CHECK(window_radius >= 1 && window_radius <= 16,
             "depth refinement: window radius must be in [1, 16] pixels, got " << window_radius);
  MVS2_CHECK(window_step >= 1 && window_step <= window_radius,
             "depth refinement: window step must be in [1, radius], got " << window_step);
  MVS2_CHECK(num_hypotheses >= 3 && num_hypotheses % 2 == 1 && num_hypotheses <= 63,
             "depth refinement: the number of depths tried must be odd, in [3, 63], got " << num_hypotheses);
  MVS2_CHECK(std::isfinite(relative_step) && relative_step > 0.0 && relative_step * (num_hypotheses / 2) < 0.5,
             "depth refinement: the relative step must be positive and the range under +-50%, got " << relative_step);
  MVS2_CHECK(std::isfinite(min_ncc) && min_ncc > -1.0 && min_ncc < 1.0,
             "depth refinement: min_ncc must be in (-1, 1), got " << min_ncc);
  MVS2_CHECK(wide_hypotheses == 0 || (wide_hypotheses >= 3 && wide_hypotheses <= 512),
             "depth refinement: the wide search's depths must be 0 (off) or in [3, 512], got " << wide_hypotheses);
  MVS2_CHECK(std::isfinite(wide_min_ncc) && wide_min_ncc > -1.0 && wide_min_ncc < 1.0,
             "depth refinement: wide_min_ncc must be in (-1, 1), got " << wide_min_ncc);
  MVS2_CHECK(std::isfinite(wide_single_min_ncc) && wide_single_min_ncc > -1.0,
             "depth refinement: wide_single_min_ncc must be above -1 (1 or more = off), got " << wide_single_min_ncc);
  MVS2_CHECK(propagation_iterations >= 0 && propagation_iterations <= 16,
             "depth refinement: propagation sweeps must be in [0, 16], got " << propagation_iterations);
  MVS2_CHECK(std::isfinite(search_min_window_std) && search_min_window_std >= 0.0,
             "depth refinement: search_min_window_std must not be negative, got " << search_min_window_std);
  MVS2_CHECK(std::isfinite(min_window_std) && min_window_std >= 0.0,
             "depth refinement: min_window_std must not be negative, got " << min_window_std);
  MVS2_CHECK(std::isfinite(perturb_below) && perturb_below >= 0.0 && perturb_below <= 1.0,
             "depth refinement: perturb_below must be in [0, 1] (0 = off), got " << perturb_below);
  MVS2_CHECK(std::isfinite(bilateral_sigma_color) && bilateral_sigma_color >= 0.0,
             "depth refinement: bilateral_sigma_color must not be negative (0 = off), got " << bilateral_sigma_color);
}

DepthRefinementStats& DepthRefinementStats::operator+=(const DepthRefinementStats& other) {
  pixels += other.pixels;
  refined += other.refined;
  flat += other.flat;
  low_score += other.low_score;
  range_edge += other.range_edge;
  wide += other.wide;
  propagated += other.propagated;
  polished += other.polished;
  perturbed += other.perturbed;
  fallback += other.fallback;
  seconds += other.seconds;
  return *this;
}

std::vector<float> GreyFromRgb(const unsigned char* rgb, int width, int height) {
  std::vector<float> grey(static_cast<size_t>(width) * height);
  for (size_t i = 0; i < grey.size(); ++i) {
    grey[i] = 0.299f * rgb[3 * i] + 0.587f * rgb[3 * i + 1] + 0.114f * rgb[3 * i + 2];
  }
  return grey;
}

namespace {

// The neighbours whose planes a pixel tries in a propagation sweep: the four next to it, and four further out
// along the same axes, so that a surface also crosses a gap of wrong pixels across the sweep's lines.
constexpr std::array<std::array<int, 2>, 8> kPropagationOffsets = {
    {{-1, 0}, {1, 0}, {0, -1}, {0, 1}, {-5, 0}, {5, 0}, {0, -5}, {0, 5}}};
// The furthest of them along an axis.
constexpr int kPropagationReach = 5;

// `mask` grown by `radius` pixels along both axes (a square of 2 * radius + 1 around every non-zero pixel).
Mask DilateMask(const Mask& mask, int radius) {
  const int width = mask.width(), height = mask.height();
  Mask rows(width, height, 0), out(width, height, 0);
  for (int r = 0; r < height; ++r) {
    int last = -radius - 1;  // the last non-zero column seen, left to right
    for (int c = 0; c < width + radius; ++c) {
      if (c < width && mask.at(r, c) != 0) last = c;
      const int target = c - radius;  // covered by a non-zero pixel within radius on either side
      if (target >= 0 && c - last <= 2 * radius) rows.at(r, target) = 1;
    }
  }
  for (int c = 0; c < width; ++c) {
    int last = -radius - 1;
    for (int r = 0; r < height + radius; ++r) {
      if (r < height && rows.at(r, c) != 0) last = r;
      const int target = r - radius;
      if (target >= 0 && r - last <= 2 * radius) out.at(target, c) = 1;
    }
  }
  return out;
}

// A neighbour's plane is tried only where it differs from the pixel's own, and from the planes tried before it,
// by more than this much depth (relative) or this cosine between normals.
constexpr float kSamePlaneDepth = 1e-3f;
constexpr float kSamePlaneCos = 0.995f;
// Planes a pixel tries per sweep, at most: those of the neighbours that scored best at their own pixels. On the
// rendered scenes and templeSparseRing 4 scored as all 8 (docs/BENCHMARKS.md, "Quality"), in less time.
constexpr int kMaxPlanesTried = 4;
// Planes of its own a pixel whose score is under DepthRefinementOptions::perturb_below tries per sweep: its plane
// with a perturbed normal, and with a perturbed normal and depth (patch match's random refinement).
constexpr int kPerturbedPlanes = 2;
constexpr int kMaxCandidates = kMaxPlanesTried + kPerturbedPlanes;

// A deterministic pseudo-random value in [-1, 1) of a pixel, a sweep and a draw (so that the maps do not depend on
// the threads).
inline float PixelRandom(int row, int col, int sweep, int draw) {
  uint32_t h = static_cast<uint32_t>(row) * 73856093u ^ static_cast<uint32_t>(col) * 19349663u ^
               static_cast<uint32_t>(sweep) * 83492791u ^ static_cast<uint32_t>(draw) * 2654435761u;
  h ^= h >> 16;
  h *= 0x7feb352du;
  h ^= h >> 15;
  h *= 0x846ca68bu;
  h ^= h >> 16;
  return static_cast<float>(h >> 8) / 8388608.0f - 1.0f;
}
constexpr uint8_t kNeverScored = 0xff;

struct SampleSums {
  float sum = 0.0f, sum_sq = 0.0f, cross = 0.0f;
};

// The bilinear sample of one tap: `grey` at (u, v), both in [0, size - 1].
inline float Sample(const float* grey, int width, float u, float v, float max_x0, float max_y0) {
  // min before the truncation, as _mm_min_ps and _mm_cvttps_epi32 do it below (the same for u, v >= 0).
  const int x0 = static_cast<int>(u < max_x0 ? u : max_x0), y0 = static_cast<int>(v < max_y0 ? v : max_y0);
  const float wx = u - static_cast<float>(x0), wy = v - static_cast<float>(y0);
  const float* q = grey + static_cast<size_t>(y0) * width + x0;
  const float top = q[0] + wx * (q[1] - q[0]);
  const float bottom = q[width] + wx * (q[width + 1] - q[width]);
  return top + wy * (bottom - top);
}

// Over the taps t < n of a window: the sums of the samples v_t of `grey` at (us[t], vs[t]), of their squares and
// of ref[t] * v_t; with kWeighted, of weights[t] * v_t and weights[t] * v_t^2 instead of the first two. Four taps
// at a time (tap t in partial sum t % 4, those partial sums added pairwise, then the last n % 4 taps one by one):
// SSE2 on x86-64, and the same operations in the same order one lane at a time elsewhere. The bilinear samples
// are independent loads; one tap at a time they left most of the loop's time to the address and weight
// arithmetic around them.
template <bool kWeighted>
SampleSums SumSamples(const float* grey, int width, int height, const float* us, const float* vs, const float* ref,
                      const float* weights, int n) {
  const float max_x0 = static_cast<float>(width - 2), max_y0 = static_cast<float>(height - 2);
  float sum[4] = {0.0f, 0.0f, 0.0f, 0.0f}, sum_sq[4] = {0.0f, 0.0f, 0.0f, 0.0f}, cross[4] = {0.0f, 0.0f, 0.0f, 0.0f};
  int t = 0;
#if defined(__SSE2__)
  const __m128 max_x = _mm_set1_ps(max_x0), max_y = _mm_set1_ps(max_y0);
  __m128 s = _mm_setzero_ps(), ss = _mm_setzero_ps(), c = _mm_setzero_ps();
  alignas(16) int32_t xi[4], yi[4];
  for (; t + 4 <= n; t += 4) {
    const __m128 u = _mm_loadu_ps(us + t), v = _mm_loadu_ps(vs + t);
    const __m128i x0 = _mm_cvttps_epi32(_mm_min_ps(u, max_x)), y0 = _mm_cvttps_epi32(_mm_min_ps(v, max_y));
    const __m128 wx = _mm_sub_ps(u, _mm_cvtepi32_ps(x0)), wy = _mm_sub_ps(v, _mm_cvtepi32_ps(y0));
    _mm_store_si128(reinterpret_cast<__m128i*>(xi), x0);
    _mm_store_si128(reinterpret_cast<__m128i*>(yi), y0);
    const float* q0 = grey + static_cast<size_t>(yi[0]) * width + xi[0];
    const float* q1 = grey + static_cast<size_t>(yi[1]) * width + xi[1];
    const float* q2 = grey + static_cast<size_t>(yi[2]) * width + xi[2];
    const float* q3 = grey + static_cast<size_t>(yi[3]) * width + xi[3];
    const __m128 a = _mm_setr_ps(q0[0], q1[0], q2[0], q3[0]);
    const __m128 b = _mm_setr_ps(q0[1], q1[1], q2[1], q3[1]);
    const __m128 d = _mm_setr_ps(q0[width], q1[width], q2[width], q3[width]);
    const __m128 e = _mm_setr_ps(q0[width + 1], q1[width + 1], q2[width + 1], q3[width + 1]);
    const __m128 top = _mm_add_ps(a, _mm_mul_ps(wx, _mm_sub_ps(b, a)));
    const __m128 bottom = _mm_add_ps(d, _mm_mul_ps(wx, _mm_sub_ps(e, d)));
    const __m128 value = _mm_add_ps(top, _mm_mul_ps(wy, _mm_sub_ps(bottom, top)));
    const __m128 weighted = kWeighted ? _mm_mul_ps(_mm_loadu_ps(weights + t), value) : value;
    s = _mm_add_ps(s, weighted);
    ss = _mm_add_ps(ss, _mm_mul_ps(weighted, value));
    c = _mm_add_ps(c, _mm_mul_ps(_mm_loadu_ps(ref + t), value));
  }
  _mm_storeu_ps(sum, s);
  _mm_storeu_ps(sum_sq, ss);
  _mm_storeu_ps(cross, c);
#else
  for (; t + 4 <= n; t += 4) {
    for (int j = 0; j < 4; ++j) {
      const float value = Sample(grey, width, us[t + j], vs[t + j], max_x0, max_y0);
      const float weighted = kWeighted ? weights[t + j] * value : value;
      sum[j] += weighted;
      sum_sq[j] += weighted * value;
      cross[j] += ref[t + j] * value;
    }
  }
#endif
  SampleSums out;
  out.sum = (sum[0] + sum[1]) + (sum[2] + sum[3]);
  out.sum_sq = (sum_sq[0] + sum_sq[1]) + (sum_sq[2] + sum_sq[3]);
  out.cross = (cross[0] + cross[1]) + (cross[2] + cross[3]);
  for (; t < n; ++t) {
    const float value = Sample(grey, width, us[t], vs[t], max_x0, max_y0);
    const float weighted = kWeighted ? weights[t] * value : value;
    out.sum += weighted;
    out.sum_sq += weighted * value;
    out.cross += ref[t] * value;
  }
  return out;
}

struct SourceGeometry {
  Eigen::Matrix3f M;  // K_s R_rs: reference-camera point to (unnormalized) source pixel
  Eigen::Vector3f b;  // K_s t_rs
  const float* grey = nullptr;
  int width = 0, height = 0;
};

}  // namespace

DepthMap RefineDepth(const RefinementView& reference, const DepthMap& depth, const std::vector<RefinementView>& sources,
                     const DepthRefinementOptions& options, DepthRefinementStats* stats, const Mask* active,
                     DepthMap* scores) {
  options.Check();
  const auto start = std::chrono::steady_clock::now();
  const int width = depth.width(), height = depth.height();
  MVS2_CHECK(reference.camera.width() == width && reference.camera.height() == height &&
                 reference.grey.size() == static_cast<size_t>(width) * height,
             "depth refinement: the reference's camera and image must be the depth map's size " << width << "x"
                                                                                                << height);
  const bool wide = options.wide_hypotheses > 0;
  MVS2_CHECK(!wide || (reference.depth_min > 0.0 && reference.depth_max > reference.depth_min),
             "depth refinement: the wide search needs the reference's depth range, got [" << reference.depth_min
                                                                                          << ", " << reference.depth_max
                                                                                          << "]");
  std::vector<SourceGeometry> geometry;
  const Eigen::Matrix3d R_ref = reference.pose.R();
  for (const RefinementView& source : sources) {
    MVS2_CHECK(source.grey.size() == static_cast<size_t>(source.camera.width()) * source.camera.height() &&
                   source.camera.width() >= 2 && source.camera.height() >= 2,
               "depth refinement: a source's image is not its camera's size");
    const Eigen::Matrix3d R_rs = source.pose.R() * R_ref.transpose();
    const Eigen::Vector3d t_rs = source.pose.t - R_rs * reference.pose.t;
    SourceGeometry g;
    g.M = (source.camera.K() * R_rs).cast<float>();
    g.b = (source.camera.K() * t_rs).cast<float>();
    g.grey = source.grey.data();
    g.width = source.camera.width();
    g.height = source.camera.height();
    geometry.push_back(g);
  }

  MVS2_CHECK(active == nullptr || (active->width() == width && active->height() == height),
             "depth refinement: the active mask must be the depth map's size " << width << "x" << height);
  DepthMap out = depth;
  if (scores != nullptr) *scores = DepthMap(width, height, std::nanf(""));
  if (geometry.empty()) {
    if (stats != nullptr) *stats = DepthRefinementStats();
    return out;
  }
  // With an active mask: the pixels whose own planes the propagation scores, those within its reach of an
  // active pixel (the propagation's offsets, at most kPropagationReach pixels along an axis).
  Mask lenders;
  if (active != nullptr) lenders = DilateMask(*active, kPropagationReach);
  auto is_active = [&](int row, int col) { return active == nullptr || active->at(row, col) != 0; };
  // The network's normals, for the first pass; released after it (the propagation needs the memory).
  NormalMap normals = NormalsFromDepth(depth, reference.camera, 0.05, 1, options.num_threads);
  const float fx = static_cast<float>(reference.camera.fx()), fy = static_cast<float>(reference.camera.fy());
  const float cx = static_cast<float>(reference.camera.cx()), cy = static_cast<float>(reference.camera.cy());
  const int R = options.window_radius, S = options.window_step;
  // The window's taps, and the four that span it. The wide search scores a sparser window (every other tap):
  // it only has to find the neighbourhood of the depth, which the local search then scores in full.
  struct Window {
    std::vector<Eigen::Vector2i> taps;
    std::vector<float> spatial;  // the bilateral weight's spatial factor of each tap
    std::array<int, 4> corners;
    int size = 0;
  };
  const bool bilateral = options.bilateral_sigma_color > 0.0;
  auto make_window = [&](int radius, int step) {
    Window w;
    const double sigma_spatial = options.window_radius;
    for (int dy = -radius; dy <= radius; dy += step) {
      for (int dx = -radius; dx <= radius; dx += step) {
        w.taps.emplace_back(dx, dy);
        w.spatial.push_back(static_cast<float>(std::exp(-(dx * dx + dy * dy) / (2.0 * sigma_spatial * sigma_spatial))));
      }
    }
    w.size = static_cast<int>(w.taps.size());
    const int per_row = 2 * radius / step + 1;
    w.corners = {0, per_row - 1, w.size - per_row, w.size - 1};
    return w;
  };
  const Window fine = make_window(R, S);
  const Window coarse = make_window(R, std::min(2 * S, R));
  const int num_taps = fine.size;
  const int K = options.num_hypotheses, center = K / 2;
  const int num_sources = static_cast<int>(geometry.size());
  const float min_var = static_cast<float>(options.min_window_std * options.min_window_std);
  const float min_search_var =
      static_cast<float>(options.search_min_window_std * options.search_min_window_std);
  std::vector<float> local_scales(K);
  for (int k = 0; k < K; ++k) local_scales[k] = 1.0f + static_cast<float>((k - center) * options.relative_step);
  // The wide search's depths, uniform in inverse depth over the reference's range.
  std::vector<float> wide_depths(std::max(0, options.wide_hypotheses));
  for (size_t k = 0; k < wide_depths.size(); ++k) {
    const double a = wide_depths.size() == 1 ? 0.5 : static_cast<double>(k) / (wide_depths.size() - 1);
    wide_depths[k] = static_cast<float>(1.0 / ((1.0 - a) / reference.depth_min + a / reference.depth_max));
  }
  const int max_k = std::max({K, options.wide_hypotheses, kMaxCandidates});
  // The bilateral weight's grey factor by the grey difference to the centre, rounded to a level.
  std::array<float, 256> grey_weight{};
  for (int level = 0; level < 256 && bilateral; ++level) {
    const double sigma = options.bilateral_sigma_color;
    grey_weight[level] = static_cast<float>(std::exp(-level * level / (2.0 * sigma * sigma)));
  }
  const bool single_source_wide = options.wide_single_min_ncc < 1.0;
  const float perturb_below = static_cast<float>(options.perturb_below);
  constexpr float kPerturbAngle = 0.35f;  // radians, halved every two sweeps
  constexpr float kPerturbDepth = 0.01f;

  std::vector<std::array<size_t, 7>> row_stats(height, std::array<size_t, 7>{});
  // Pixels the wide search placed (their window was fronto-parallel), and the normals of the refined map that
  // the second pass gives their windows.
  Mask from_wide(width, height, 0);
  NormalMap wide_normals;
  // The propagation's state: the planes of the sweep before (depth and normal) and each pixel's best score so
  // far (NaN = not scored yet; -2 = no plane of it was seen by two sources), and the planes it writes.
  DepthMap prev_depth;
  NormalMap prev_normals, next_normals;
  DepthMap best_scores, prev_scores;
  // When each pixel's plane was last written (0 = before the sweeps, s + 1 = in sweep s), and for each pixel and
  // neighbour offset the stamp of the neighbour's plane that the pixel last scored (kNeverScored: none). The
  // score of a neighbour's plane at a pixel depends on nothing else, and a pixel's best score only rises, so a
  // plane scored there before and not taken would not be taken now: it is ranked among the candidates as before
  // but not scored again. The maps are the same as when every candidate is scored, in less time.
  std::vector<uint8_t> plane_stamps, prev_stamps;
  std::vector<std::array<uint8_t, kPropagationOffsets.size()>> scored_stamps;
  std::vector<size_t> line_propagated(std::max(width, height), 0), line_perturbed(std::max(width, height), 0);
  bool propagation_forward = true;
  int current_sweep = 0;
  // The passes of process_row: every pixel with depth (row_index a row); a local search again for those of the
  // wide search, now with the normal of their refined neighbourhood (a row); the propagation's scoring of every
  // pixel's own plane (a row), and its sweeps along a row or down a column (row_index that column).
  enum Pass { kSearch, kWideAgain, kScoreOwnPlanes, kSweepRow, kSweepColumn, kPolish };
  auto process_row = [&](size_t row_index, Pass pass) {
    int row = static_cast<int>(row_index);  // the propagation's column sweeps move it
    // pixels, refined, flat, low score, range edge, found by the wide search, polished
    std::array<size_t, 7>& counts = row_stats[row];
    std::vector<float> ref_values(num_taps), tap_weights(num_taps);
    std::vector<Eigen::Vector3f> tap_points(num_taps);
    std::vector<float> tap_depths(num_taps);
    std::vector<float> ax(num_taps), ay(num_taps), az(num_taps);
    std::vector<float> us(num_taps), vs(num_taps), scales(max_k);
    std::vector<float> plane_scales(static_cast<size_t>(num_taps) * kMaxCandidates);
    std::vector<float> scores(static_cast<size_t>(num_sources) * max_k), aggregated(max_k), valid_scores;
    // The reference window's sum of squared deviations from its mean (its texture), and the same weighted as
    // the NCC weighs its taps (ncc_var; var without the bilateral weights).
    float var = 0.0f, ncc_var = 0.0f;
    const Window* w = &fine;
    bool strict = false;

    // The window's points on the plane through the point at depth d of pixel (row, col) with normal n (camera
    // frame, facing the camera); fronto-parallel where n is unknown or the plane is seen at a grazing angle.
    // tap_points = the rays of the window's taps at pixel (row, col), at unit depth.
    auto load_rays = [&](int col) {
      for (int t = 0; t < w->size; ++t) {
        tap_points[t] = Eigen::Vector3f((col + w->taps[t].x() - cx) / fx, (row + w->taps[t].y() - cy) / fy, 1.0f);
      }
    };
    // depths[t] = the depth along tap t's ray (tap_points, at unit depth) of the plane with normal n
    // through the point at depth d whose product with n is nX; d at every tap (fronto-parallel) where the plane
    // is seen at a grazing angle.
    auto plane_tap_depths = [&](float d, const Eigen::Vector3f& n, float nX, float* depths) {
      bool planar = true;
      for (int t = 0; t < w->size && planar; ++t) {
        const float denom = n.dot(tap_points[t]);
        const float z = std::abs(denom) > 1e-6f ? nX / denom : -1.0f;
        if (!(z > 0.5f * d && z < 2.0f * d)) planar = false;
        depths[t] = z;
      }
      if (planar) return;
      for (int t = 0; t < w->size; ++t) depths[t] = d;
    };
    auto place_window = [&](int col, float d, Eigen::Vector3f n) {
      if (n.squaredNorm() < 0.5f) n = Eigen::Vector3f(0.0f, 0.0f, -1.0f);
      const Eigen::Vector3f X((col - cx) / fx * d, (row - cy) / fy * d, d);
      load_rays(col);
      plane_tap_depths(d, n, n.dot(X), tap_depths.data());
      for (int t = 0; t < w->size; ++t) tap_points[t] = tap_points[t] * tap_depths[t];
    };

    // aggregated[0, n) for the window at tap_points scaled by scales[0, n) (the plane moved along the rays):
    // the mean of the better half of the sources that see the whole window; -2 where none does. Returns the
    // best index, -1 when no source sees the window at any scale.
    // With per_tap (the propagation's planes), plane k's tap t is scaled by plane_scales[k * num_taps + t] instead:
    // tap_points are then the taps' rays at unit depth and each plane gives every tap its own depth.
    auto sweep_impl = [&](int n, auto per_tap) {
      constexpr bool kPerTap = decltype(per_tap)::value;
      for (int s = 0; s < num_sources; ++s) {
        const SourceGeometry& g = geometry[s];
        for (int t = 0; t < w->size; ++t) {
          const Eigen::Vector3f a = g.M * tap_points[t];
          ax[t] = a.x();
          ay[t] = a.y();
          az[t] = a.z();
        }
        const float bx = g.b.x(), by = g.b.y(), bz = g.b.z();
        const float max_u = g.width - 1.0f, max_v = g.height - 1.0f;
        // Plane by plane: the window's image in the source is the plane's homography of it, inside the image where
        // its four corners are, with positive depth there (then the depth is positive across it); then every tap's
        // projection at once (the compiler vectorizes it), and the bilinear samples' sums, in registers.
        for (int k = 0; k < n; ++k) {
          const float* tap_scales = kPerTap ? plane_scales.data() + static_cast<size_t>(k) * num_taps : nullptr;
          auto scale = [&](int t) { return kPerTap ? tap_scales[t] : scales[k]; };
          bool inside = true;
          for (const int t : w->corners) {
            // 0 <= u <= max_u with u = x / z, z > 0, without the divisions.
            const float z = scale(t) * az[t] + bz;
            const float x = scale(t) * ax[t] + bx, y = scale(t) * ay[t] + by;
            if (!(z > 0.0f && x >= 0.0f && y >= 0.0f && x <= max_u * z && y <= max_v * z)) inside = false;
          }
          float& score = scores[static_cast<size_t>(s) * n + k];
          score = std::nanf("");
          if (!inside) continue;
          for (int t = 0; t < w->size; ++t) {
            const float st = scale(t);
            const float inv_z = 1.0f / (st * az[t] + bz);
            us[t] = std::max(0.0f, std::min(max_u, (st * ax[t] + bx) * inv_z));
            vs[t] = std::max(0.0f, std::min(max_v, (st * ay[t] + by) * inv_z));
          }
          // ref_values are centred, so `cross` is the covariance's sum.
          // With the bilateral weights (normalized to sum to the window's size), ref_values are weighted too.
          const SampleSums sums =
              bilateral ? SumSamples<true>(g.grey, g.width, g.height, us.data(), vs.data(), ref_values.data(),
                                           tap_weights.data(), w->size)
                        : SumSamples<false>(g.grey, g.width, g.height, us.data(), vs.data(), ref_values.data(),
                                            nullptr, w->size);
          const float src_var = sums.sum_sq - sums.sum * sums.sum / w->size;
          // A window whose weighted variance vanishes (weights that underflow at a small sigma) scores nothing.
          score = src_var > 1e-3f && ncc_var > 1e-3f ? sums.cross / std::sqrt(ncc_var * src_var) : 0.0f;
        }
      }
      // The wide search (strict) needs two sources to agree: one source alone finds a match somewhere along a
      // long enough range.
      const size_t needed = strict ? std::min<size_t>(2, num_sources) : 1;
      int best = -1;
      for (int k = 0; k < n; ++k) {
        size_t num_valid = 0;
        float total = 0.0f, top = -2.0f;
        for (int s = 0; s < num_sources; ++s) {
          const float v = scores[static_cast<size_t>(s) * n + k];
          if (std::isnan(v)) continue;
          ++num_valid;
          total += v;
          top = std::max(top, v);
        }
        if (num_valid < needed) {
          aggregated[k] = -2.0f;
          continue;
        }
        const size_t keep = std::max(needed, (num_valid + 1) / 2);
        if (keep == 1) {
          aggregated[k] = top;
        } else if (keep == num_valid && keep <= 2) {
          aggregated[k] = total / keep;  // the sum of two in either order
        } else {
          valid_scores.clear();
          for (int s = 0; s < num_sources; ++s) {
            const float v = scores[static_cast<size_t>(s) * n + k];
            if (!std::isnan(v)) valid_scores.push_back(v);
          }
          std::partial_sort(valid_scores.begin(), valid_scores.begin() + keep, valid_scores.end(),
                            std::greater<float>());
          total = 0.0f;
          for (size_t i = 0; i < keep; ++i) total += valid_scores[i];
          aggregated[k] = total / keep;
        }
        if (best < 0 || aggregated[k] > aggregated[best]) best = k;
      }
      return best;
    };
    auto sweep = [&](int n) { return sweep_impl(n, std::false_type()); };
    auto sweep_planes = [&](int n) { return sweep_impl(n, std::true_type()); };

    // The local search around depth d with normal n: 0 and the refined depth, or why not (3 low score,
    // 4 range edge).
    auto local_search = [&](int col, float d, const Eigen::Vector3f& n, float* refined, float* score) {
      place_window(col, d, n);
      std::copy(local_scales.begin(), local_scales.end(), scales.begin());
      const int best = sweep(K);
      *score = best < 0 ? -2.0f : aggregated[best];
      if (best < 0 || aggregated[best] < options.min_ncc) return 3;
      if (best == 0 || best == K - 1 || aggregated[best - 1] < -1.5f || aggregated[best + 1] < -1.5f) return 4;
      const float a = aggregated[best - 1], b = aggregated[best], c = aggregated[best + 1];
      const float curvature = a - 2.0f * b + c;
      float offset = curvature < 0.0f ? 0.5f * (a - c) / curvature : 0.0f;
      offset = std::max(-0.5f, std::min(0.5f, offset));
      *refined = d * (1.0f + static_cast<float>((best - center + offset) * options.relative_step));
      return 0;
    };

    // The reference window at (row, col), centred; false where it is flat.
    auto load_window = [&](int col) {
      // Sums in locals: `var` is captured by reference, and the compiler keeps it in memory.
      float mean = 0.0f;
      for (int t = 0; t < w->size; ++t) {
        ref_values[t] = reference.grey[static_cast<size_t>(row + w->taps[t].y()) * width + col + w->taps[t].x()];
        mean += ref_values[t];
      }
      mean /= w->size;
      float sum_sq = 0.0f;
      for (int t = 0; t < w->size; ++t) sum_sq += (ref_values[t] - mean) * (ref_values[t] - mean);
      var = sum_sq;
      if (!bilateral) {
        for (int t = 0; t < w->size; ++t) ref_values[t] -= mean;
        ncc_var = var;
        return var / w->size >= min_var;
      }
      // The bilateral weights, normalized to sum to w->size; ref_values the weighted deviations from the
      // weighted mean, so that their products with the source's samples sum to the weighted covariance.
      const float centre = reference.grey[static_cast<size_t>(row) * width + col];
      float weight_sum = 0.0f, weighted_mean = 0.0f;
      for (int t = 0; t < w->size; ++t) {
        const int level = std::min(255, static_cast<int>(std::abs(ref_values[t] - centre) + 0.5f));
        tap_weights[t] = w->spatial[t] * grey_weight[level];
        weight_sum += tap_weights[t];
        weighted_mean += tap_weights[t] * ref_values[t];
      }
      weighted_mean /= weight_sum;
      const float normalize = w->size / weight_sum;
      float weighted_sq = 0.0f;
      for (int t = 0; t < w->size; ++t) {
        tap_weights[t] *= normalize;
        const float deviation = ref_values[t] - weighted_mean;
        ref_values[t] = tap_weights[t] * deviation;
        weighted_sq += ref_values[t] * deviation;
      }
      ncc_var = weighted_sq;
      return var / w->size >= min_var;
    };

    if (pass == kScoreOwnPlanes || pass == kSweepRow || pass == kSweepColumn) {
      // The propagation. kScoreOwnPlanes scores the own plane of every pixel whose window has the searches'
      // texture (search_min_window_std; row by row); the others take no part. kSweepRow then sweeps along
      // this row (index = row), kSweepColumn down a column (index = column), forwards or backwards by
      // `propagation_forward`, patch-match style: each textured pixel tries the planes of those of its
      // neighbours that scored better than it at their own pixels (the best kMaxPlanesTried of them), through its own
      // ray, and takes the best that both sources see. Neighbours on the sweep's own line are read as this sweep
      // left them (the pixel before has just been updated, so a plane crosses the image in one sweep); the
      // others as the sweep before left them, which no other thread writes.
      // Scored as the local search is (the mean of the better half of the sources that see the window), not as
      // strictly as the wide search: a neighbour's plane is no long range in which one source finds a match
      // somewhere, and parts of a surface that one of two sources cannot see (occluded in it) take it over too.
      strict = false;
      w = &fine;
      const Eigen::Vector3f fronto(0.0f, 0.0f, -1.0f);
      const bool along_row = pass != kSweepColumn;
      const int line = static_cast<int>(row_index);
      const int length = along_row ? width : height;
      std::array<float, kMaxCandidates> plane_depth{}, plane_rank{};
      std::array<Eigen::Vector3f, kMaxCandidates> plane_normal;
      std::array<int, kMaxCandidates> plane_offset{};
      std::array<uint8_t, kMaxCandidates> plane_stamp{};
      // Scores planes [0, num_planes) at pixel (row, col) into aggregated[]; the best index, or -1.
      auto score_planes = [&](int col, const Eigen::Vector3f& ray, int num_planes) {
        // Every plane's depth at every tap, on the taps' rays at unit depth.
        load_rays(col);
        for (int k = 0; k < num_planes; ++k) {
          plane_tap_depths(plane_depth[k], plane_normal[k], plane_normal[k].dot(ray) * plane_depth[k],
                           plane_scales.data() + static_cast<size_t>(k) * num_taps);
        }
        return sweep_planes(num_planes);
      };
      // The random refinement's spread of this sweep: the tangent of its angle, halved every two sweeps.
      const float perturb_spread =
          std::tan(kPerturbAngle / static_cast<float>(1 << std::min(current_sweep / 2, 8)));
      for (int i = 0; i < length; ++i) {
        const int pos = propagation_forward ? i : length - 1 - i;
        row = along_row ? line : pos;
        const int col = along_row ? pos : line;
        const float d = out.at(row, col);
        if (!(d > 0.0f) || row - R < 0 || col - R < 0 || row + R >= height || col + R >= width) continue;
        float& best = best_scores.at(row, col);
        // The sweeps skip what the scoring pass left unscored: flat windows.
        if (pass != kScoreOwnPlanes && (std::isnan(best) || !is_active(row, col))) continue;
        if (pass == kScoreOwnPlanes && active != nullptr && lenders.at(row, col) == 0) continue;
        if (pass == kScoreOwnPlanes && (!load_window(col) || var / w->size < min_search_var)) continue;
        Eigen::Vector3f n = next_normals.normal(row, col);
        if (n.squaredNorm() < 0.5f) n = fronto;
        const Eigen::Vector3f ray((col - cx) / fx, (row - cy) / fy, 1.0f);
        if (pass == kScoreOwnPlanes) {
          plane_depth[0] = d;
          plane_normal[0] = n;
          best = score_planes(col, ray, 1) < 0 ? -2.0f : aggregated[0];
          continue;
        }
        int num_planes = 0;
        const size_t pixel = static_cast<size_t>(row) * width + col;
        for (size_t j = 0; j < kPropagationOffsets.size(); ++j) {
          const auto& offset = kPropagationOffsets[j];
          const int r = row + offset[1], c = col + offset[0];
          if (r < 0 || c < 0 || r >= height || c >= width) continue;
          const bool on_line = along_row ? r == row : c == col;
          const float rank = on_line ? best_scores.at(r, c) : prev_scores.at(r, c);
          if (!(rank > best)) continue;  // also where the neighbour has no score
          const float dn = on_line ? out.at(r, c) : prev_depth.at(r, c);
          Eigen::Vector3f nn = on_line ? next_normals.normal(r, c) : prev_normals.normal(r, c);
          if (nn.squaredNorm() < 0.5f) nn = fronto;
          // The neighbour's plane through this pixel's ray; planes seen edge-on are not tried.
          const Eigen::Vector3f Xn((c - cx) / fx * dn, (r - cy) / fy * dn, dn);
          const float denom = nn.dot(ray);
          if (std::abs(denom) < 1e-6f) continue;
          const float z = nn.dot(Xn) / denom;
          if (!(z > 0.8f * dn && z < 1.25f * dn)) continue;
          if (std::abs(z - d) < kSamePlaneDepth * d && nn.dot(n) > kSamePlaneCos) continue;
          bool seen = false;
          for (int k = 0; k < num_planes && !seen; ++k) {
            seen = std::abs(z - plane_depth[k]) < kSamePlaneDepth * z && nn.dot(plane_normal[k]) > kSamePlaneCos;
          }
          if (seen) continue;
          // Kept in order of rank, the best kMaxPlanesTried.
          int k = std::min(num_planes, kMaxPlanesTried - 1);
          if (num_planes == kMaxPlanesTried && rank <= plane_rank[k]) continue;
          for (; k > 0 && plane_rank[k - 1] < rank; --k) {
            plane_depth[k] = plane_depth[k - 1];
            plane_normal[k] = plane_normal[k - 1];
            plane_rank[k] = plane_rank[k - 1];
            plane_offset[k] = plane_offset[k - 1];
            plane_stamp[k] = plane_stamp[k - 1];
          }
          plane_depth[k] = z;
          plane_normal[k] = nn;
          plane_rank[k] = rank;
          plane_offset[k] = static_cast<int>(j);
          plane_stamp[k] = on_line ? plane_stamps[static_cast<size_t>(r) * width + c]
                                   : prev_stamps[static_cast<size_t>(r) * width + c];
          num_planes = std::min(num_planes + 1, kMaxPlanesTried);
        }
        // The candidates this pixel has scored before (the same neighbour, its plane unchanged) are not scored
        // again: they were not taken then, and would not be now.
        std::array<uint8_t, kPropagationOffsets.size()>& scored = scored_stamps[pixel];
        int num_new = 0;
        for (int k = 0; k < num_planes; ++k) {
          if (scored[plane_offset[k]] == plane_stamp[k]) continue;
          scored[plane_offset[k]] = plane_stamp[k];
          plane_depth[num_new] = plane_depth[k];
          plane_normal[num_new] = plane_normal[k];
          ++num_new;
        }
        num_planes = num_new;
        const int num_neighbour_planes = num_planes;
        if (perturb_below > 0.0f && best < perturb_below) {
          // Its own plane with a random normal within the sweep's spread, and that with its depth moved too.
          for (int k = 0; k < kPerturbedPlanes; ++k) {
            Eigen::Vector3f r(PixelRandom(row, col, current_sweep, 4 * k), PixelRandom(row, col, current_sweep, 4 * k + 1),
                              PixelRandom(row, col, current_sweep, 4 * k + 2));
            Eigen::Vector3f nn = (n + perturb_spread * r).normalized();
            if (!(nn.dot(ray) < -0.1f * ray.norm())) continue;  // facing the camera, not edge-on
            const float dd = k == 0 ? d : d * (1.0f + kPerturbDepth * PixelRandom(row, col, current_sweep, 4 * k + 3));
            plane_depth[num_planes] = dd;
            plane_normal[num_planes] = nn;
            ++num_planes;
          }
        }
        if (num_planes == 0) continue;
        load_window(col);
        if (score_planes(col, ray, num_planes) < 0) continue;
        int chosen = -1;
        for (int k = 0; k < num_planes; ++k) {
          if (aggregated[k] > best && aggregated[k] >= options.min_ncc) {
            best = aggregated[k];
            chosen = k;
          }
        }
        if (chosen >= 0) {
          out.at(row, col) = plane_depth[chosen];
          next_normals.set_normal(row, col, plane_normal[chosen]);
          plane_stamps[pixel] = static_cast<uint8_t>(current_sweep + 1);
          ++(chosen < num_neighbour_planes ? line_propagated : line_perturbed)[line];
        }
      }
      return;
    }
    if (pass == kPolish) {
      // Reads only this pixel's depth and normal, and writes only its depth: rows are independent.
      strict = false;
      w = &fine;
      if (row - R < 0 || row + R >= height) return;
      for (int col = R; col + R < width; ++col) {
        if (plane_stamps[static_cast<size_t>(row) * width + col] == 0 || !is_active(row, col)) continue;
        float refined = 0.0f, score = 0.0f;
        if (load_window(col) &&
            local_search(col, out.at(row, col), next_normals.normal(row, col), &refined, &score) == 0) {
          out.at(row, col) = refined;
          ++counts[6];
        }
      }
      return;
    }
    if (pass == kWideAgain) {
      for (int col = 0; col < width; ++col) {
        if (from_wide.at(row, col) == 0) continue;
        strict = true;
        float refined = 0.0f, score = 0.0f;
        if (load_window(col) &&
            local_search(col, out.at(row, col), wide_normals.normal(row, col), &refined, &score) == 0) {
          out.at(row, col) = refined;
        }
      }
      return;
    }
    for (int col = 0; col < width; ++col) {
      const float d = depth.at(row, col);
      if (!(d > 0.0f) || !is_active(row, col)) continue;
      ++counts[0];
      if (row - R < 0 || col - R < 0 || row + R >= height || col + R >= width) {
        ++counts[3];
        continue;
      }
      if (!load_window(col)) {
        ++counts[2];
        continue;
      }
      float refined = d, score = 0.0f;
      const int status = local_search(col, d, normals.normal(row, col), &refined, &score);
      if (status == 0) {
        out.at(row, col) = refined;
        ++counts[1];
        continue;
      }
      if (wide) {
        // The photos do not confirm the network near its depth: sweep the whole range with a fronto-parallel
        // window, then search locally around the best depth; kept only when that confirms it as well.
        const Eigen::Vector3f fronto(0.0f, 0.0f, -1.0f);
        w = &coarse;
        strict = true;
        const bool textured = load_window(col) && var / w->size >= min_search_var;
        place_window(col, d, fronto);
        for (size_t k = 0; k < wide_depths.size(); ++k) scales[k] = wide_depths[k] / d;
        const int n = static_cast<int>(wide_depths.size());
        const int best = textured ? sweep(n) : -1;
        // Where no two sources agree, the depth of the best single-source score of the sweep (scores[] holds
        // them source by source until the local searches below overwrite it).
        int single = -1;
        float single_score = -2.0f;
        for (int s = 0; best >= 0 && single_source_wide && s < num_sources; ++s) {
          for (int k = 0; k < n; ++k) {
            const float v = scores[static_cast<size_t>(s) * n + k];
            if (v > single_score) {  // false for NaN (the source does not see the window)
              single_score = v;
              single = k;
            }
          }
        }
        w = &fine;
        load_window(col);
        bool found = best >= 0 && aggregated[best] >= options.wide_min_ncc &&
                     local_search(col, wide_depths[best], fronto, &refined, &score) == 0 &&
                     score >= options.wide_min_ncc;
        strict = false;
        // Then one source suffices at the higher score, where the local search around its depth (scored as
        // usual) confirms it as highly.
        if (!found && single >= 0 && single_score >= options.wide_single_min_ncc) {
          found = local_search(col, wide_depths[single], fronto, &refined, &score) == 0 &&
                  score >= options.wide_single_min_ncc;
        }
        if (found) {
          out.at(row, col) = refined;
          from_wide.at(row, col) = 1;
          ++counts[5];
          continue;
        }
      }
      ++counts[status];
    }
  };
  ParallelFor(height, options.num_threads, [&](size_t row, int) { process_row(row, kSearch); });
  if (wide) {
    // The second pass reads only the normals, computed before it starts, and writes only its own pixels.
    wide_normals = NormalsFromDepth(out, reference.camera, 0.05, kRefinedNormalStride, options.num_threads);
    ParallelFor(height, options.num_threads, [&](size_t row, int) { process_row(row, kWideAgain); });
  }
  normals = NormalMap();
  wide_normals = NormalMap();
  from_wide = Mask();
  if (options.propagation_iterations > 0 || scores != nullptr) {
    next_normals = NormalsFromDepth(out, reference.camera, 0.05, kRefinedNormalStride, options.num_threads);
    best_scores = DepthMap(width, height, std::nanf(""));
    plane_stamps.assign(static_cast<size_t>(width) * height, 0);
    std::array<uint8_t, kPropagationOffsets.size()> never;
    never.fill(kNeverScored);
    scored_stamps.assign(static_cast<size_t>(width) * height, never);
    propagation_forward = true;
    ParallelFor(height, options.num_threads, [&](size_t row, int) { process_row(row, kScoreOwnPlanes); });
    // Sweeps along rows and down columns in turn, forwards then backwards: right, down, left, up, ...
    for (int sweep = 0; sweep < options.propagation_iterations; ++sweep) {
      prev_depth = out;
      prev_normals = next_normals;
      prev_scores = best_scores;
      prev_stamps = plane_stamps;
      current_sweep = sweep;
      const bool along_rows = sweep % 2 == 0;
      propagation_forward = (sweep / 2) % 2 == 0;
      ParallelFor(along_rows ? height : width, options.num_threads,
                  [&](size_t line, int) { process_row(line, along_rows ? kSweepRow : kSweepColumn); });
    }
    if (options.polish && options.propagation_iterations > 0) {
      ParallelFor(height, options.num_threads, [&](size_t row, int) { process_row(row, kPolish); });
    }
    if (scores != nullptr) *scores = std::move(best_scores);
  }
  if (stats != nullptr) {
    *stats = DepthRefinementStats();
    for (const auto& c : row_stats) {
      stats->pixels += c[0];
      stats->refined += c[1];
      stats->flat += c[2];
      stats->low_score += c[3];
      stats->range_edge += c[4];
      stats->wide += c[5];
      stats->polished += c[6];
    }
    for (const size_t p : line_propagated) stats->propagated += p;
    for (const size_t p : line_perturbed) stats->perturbed += p;
    stats->seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  }
  return out;
}

}  // namespace network
}  // namespace mvs2
