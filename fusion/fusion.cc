#include "fusion/fusion.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <list>
#include <map>
#include <memory>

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

// A view's maps with everything derived once per load: the camera at the depth map's size and the pose.
struct LoadedView {
  ViewMaps maps;
  Camera camera;
  Eigen::Matrix3d R;  // world to camera
  Eigen::Vector3d t;
  int width = 0;
  int height = 0;
  // The map-sized camera's intrinsics, unpacked once: the inner loop projects hundreds of millions of times.
  double fx = 1, fy = 1, cx = 0, cy = 0;

  // Camera-frame point of map pixel (row, col) at depth d (core/depth_geometry.h's convention).
  Eigen::Vector3d PointAt(int row, int col, double d) const {
    return {(col + kMapPixelOffset - cx) / fx * d, (row + kMapPixelOffset - cy) / fy * d, d};
  }
  // Camera-frame unit normal (normalised at load), or zero when the view has none there.
  Eigen::Vector3d NormalAt(int row, int col) const {
    if (maps.normals.empty()) return Eigen::Vector3d::Zero();
    return maps.normals.normal(row, col).cast<double>();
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

Eigen::Vector3d ColorAt(const LoadedView& v, int row, int col) {
  if (v.maps.image.empty()) return Eigen::Vector3d::Zero();
  const uint8_t* rgb = SampleAtMapPixel(v.maps.image, row, col, v.width, v.height);
  return Eigen::Vector3d(rgb[0], rgb[1], rgb[2]);
}

// Checks a loader's maps and derives what the fusion needs from them.
std::unique_ptr<LoadedView> Prepare(const View& view, ViewMaps maps, const FusionOptions& options) {
  auto loaded = std::make_unique<LoadedView>();
  loaded->maps = std::move(maps);
  const ViewMaps& m = loaded->maps;
  MVS2_CHECK(!m.depth.empty(), "image '" << view.name << "': no depth map to fuse");
  loaded->width = m.depth.width();
  loaded->height = m.depth.height();
  auto check_size = [&](int w, int h, const char* what) {
    MVS2_CHECK(w == loaded->width && h == loaded->height,
               "image '" << view.name << "': " << what << " is " << w << "x" << h << " but the depth map is "
                         << loaded->width << "x" << loaded->height);
  };
  if (!m.normals.empty()) check_size(m.normals.width(), m.normals.height(), "the normal map");
  if (!m.confidence.empty()) check_size(m.confidence.width(), m.confidence.height(), "the confidence map");
  MVS2_CHECK(options.min_confidence <= 0 || !m.confidence.empty(),
             "image '" << view.name << "': min_confidence is set but there is no confidence map");
  // Unit normals once here, so the inner loop compares them with a dot product.
  NormalMap& normals = loaded->maps.normals;
  for (int r = 0; r < normals.height(); ++r)
    for (int c = 0; c < normals.width(); ++c) {
      const Eigen::Vector3f n = normals.normal(r, c);
      const float norm = n.norm();
      if (norm > 0) normals.set_normal(r, c, n / norm);
    }
  loaded->camera = CameraForMap(view.camera, loaded->width, loaded->height);
  loaded->fx = loaded->camera.fx();
  loaded->fy = loaded->camera.fy();
  loaded->cx = loaded->camera.cx();
  loaded->cy = loaded->camera.cy();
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
      std::vector<bool>& consumed = consumed_[index];
      if (consumed.empty()) consumed.assign(pixels, false);
      MVS2_CHECK_EQ(consumed.size(), pixels, "image '" << views_[index].name << "': the depth map changed size");
      resident_[index] = std::move(loaded[k]);
    }
    stats->num_map_loads += missing.size();
    stats->max_cached_views = std::max(stats->max_cached_views, resident_.size());
    std::vector<const LoadedView*> out;
    for (int index : indices) out.push_back(resident_.at(index).get());
    return out;
  }

  std::vector<bool>& consumed(int index) { return consumed_[index]; }

 private:
  const ViewSet& views_;
  const MapLoader& loader_;
  const FusionOptions& options_;
  ThreadPool* pool_;
  std::map<int, std::unique_ptr<LoadedView>> resident_;
  std::list<int> lru_;
  std::vector<std::vector<bool>> consumed_;
};

// Whether a pixel may be fused at all: valid depth, allowed by the mask, confident enough.
bool Usable(const LoadedView& v, int row, int col, float min_confidence) {
  if (!(v.maps.depth.at(row, col) > 0.0f)) return false;
  if (!v.maps.mask.empty() && *SampleAtMapPixel(v.maps.mask, row, col, v.width, v.height) == 0) return false;
  if (min_confidence > 0 && v.maps.confidence.at(row, col) < min_confidence) return false;
  return true;
}

// Reference camera to neighbour camera: x_nb = R x_ref + t.
struct PairTransform {
  Eigen::Matrix3d R;
  Eigen::Vector3d t;
};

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
  // The point in world coordinates, as committed when every member is still free.
  Eigen::Vector3f xyz;
  Eigen::Vector3f normal;
  Eigen::Matrix<uint8_t, 3, 1> rgb;
};

struct RowCandidates {
  std::vector<Candidate> candidates;
  std::vector<Member> members;
};

// The mean position, normal and colour of the reference pixel and the given members (those not yet consumed
// when `skip_consumed` is given), in world coordinates, into the candidate; returns how many pixels it used.
int MeanPoint(const LoadedView& ref, int row, const std::vector<const LoadedView*>& loaded,
              const std::vector<PairTransform>& transforms, const Member* members, int num_members,
              const std::vector<std::vector<bool>*>* skip_consumed, Candidate* c) {
  Eigen::Vector3d xyz = ref.PointAt(row, c->col, ref.maps.depth.at(row, c->col));
  Eigen::Vector3d normal = ref.NormalAt(row, c->col);
  Eigen::Vector3d rgb = ColorAt(ref, row, c->col);
  int count = 1;
  for (int m = 0; m < num_members; ++m) {
    const Member& member = members[m];
    if (skip_consumed != nullptr && (*(*skip_consumed)[member.slot])[member.pixel]) continue;
    const LoadedView& nb = *loaded[member.slot];
    const PairTransform& T = transforms[member.slot];
    const int r = member.pixel / nb.width, col = member.pixel % nb.width;
    xyz += T.R.transpose() * (nb.PointAt(r, col, nb.maps.depth.at(r, col)) - T.t);
    normal += T.R.transpose() * nb.NormalAt(r, col);
    rgb += ColorAt(nb, r, col);
    ++count;
  }
  c->xyz = (ref.R.transpose() * (xyz / count - ref.t)).cast<float>();
  const double normal_norm = normal.norm();
  c->normal = normal_norm > 0 ? Eigen::Vector3f((ref.R.transpose() * (normal / normal_norm)).cast<float>())
                              : Eigen::Vector3f::Zero();
  for (int ch = 0; ch < 3; ++ch) {
    c->rgb[ch] = static_cast<uint8_t>(std::lround(std::clamp(rgb[ch] / count, 0.0, 255.0)));
  }
  return count;
}

}  // namespace

std::vector<FusedPoint> FuseDepthMaps(const ViewSet& views, const MapLoader& loader, const FusionOptions& options,
                                      FusionStats* stats_out) {
  options.Check();
  const auto start = std::chrono::steady_clock::now();
  FusionStats stats;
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
  // The cloud as flat arrays while it grows; FusedPoints are built once at the end.
  std::vector<Eigen::Vector3f> out_xyz, out_normal;
  std::vector<Eigen::Matrix<uint8_t, 3, 1>> out_rgb;
  std::vector<uint32_t> out_visibility;
  std::vector<size_t> out_visibility_end;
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
    std::vector<std::vector<bool>*> consumed;
    for (int index : needed) consumed.push_back(&cache.consumed(index));
    const std::vector<bool>& ref_consumed = *consumed[0];
    std::vector<PairTransform> transforms(loaded.size());
    for (size_t s = 1; s < loaded.size(); ++s) {
      transforms[s].R = loaded[s]->R * ref.R.transpose();
      transforms[s].t = loaded[s]->t - transforms[s].R * ref.t;
    }

    for (int row0 = 0; row0 < ref.height; row0 += options.rows_per_block) {
      const int row1 = std::min(ref.height, row0 + options.rows_per_block);
      std::vector<RowCandidates> rows(row1 - row0);
      std::vector<size_t> valid_per_row(rows.size(), 0);
      // Candidates of each row in parallel: read-only on the maps and the consumed masks.
      pool.ParallelFor(rows.size(), [&](size_t k, int) {
        const int row = row0 + static_cast<int>(k);
        RowCandidates& out = rows[k];
        for (int col = 0; col < ref.width; ++col) {
          if (!Usable(ref, row, col, options.min_confidence)) continue;
          ++valid_per_row[k];
          if (ref_consumed[static_cast<size_t>(row) * ref.width + col]) continue;
          const Eigen::Vector3d X = ref.PointAt(row, col, ref.maps.depth.at(row, col));
          const Eigen::Vector3d ref_normal = ref.NormalAt(row, col);
          const double ref_u = col + kMapPixelOffset, ref_v = row + kMapPixelOffset;
          Candidate candidate;
          candidate.col = col;
          candidate.first_member = static_cast<int>(out.members.size());
          for (size_t s = 1; s < loaded.size(); ++s) {
            const LoadedView& nb = *loaded[s];
            const PairTransform& T = transforms[s];
            const Eigen::Vector3d Xj = T.R * X + T.t;
            if (Xj.z() <= 0) continue;
            // The nearest map pixel: floor(u + 0.5 - offset), with truncation once the value is known >= 0.
            const double inv_z = 1.0 / Xj.z();
            const double uf = nb.fx * Xj.x() * inv_z + nb.cx + (0.5 - kMapPixelOffset);
            const double vf = nb.fy * Xj.y() * inv_z + nb.cy + (0.5 - kMapPixelOffset);
            if (!(uf >= 0 && vf >= 0 && uf < nb.width && vf < nb.height)) continue;
            const int c = static_cast<int>(uf), r = static_cast<int>(vf);
            const int pixel = r * nb.width + c;
            const double dj = nb.maps.depth.data()[pixel];
            if (!(dj > 0) || std::abs(Xj.z() - dj) > options.max_depth_error * dj) continue;
            if ((*consumed[s])[pixel] || !Usable(nb, r, c, options.min_confidence)) continue;
            // The neighbour's own point, back in the reference camera, must land near the reference pixel.
            const Eigen::Vector3d back = T.R.transpose() * (nb.PointAt(r, c, dj) - T.t);
            if (back.z() <= 0) continue;
            const double du = ref.fx * back.x() / back.z() + ref.cx - ref_u;
            const double dv = ref.fy * back.y() / back.z() + ref.cy - ref_v;
            if (du * du + dv * dv > max_reproj_sq) continue;
            if (ref_normal.squaredNorm() > 0) {
              const Eigen::Vector3d nj = nb.NormalAt(r, c);
              if (nj.squaredNorm() > 0 && ref_normal.dot(T.R.transpose() * nj) < cos_max_normal) continue;
            }
            out.members.push_back({static_cast<int>(s), pixel});
          }
          candidate.num_members = static_cast<int>(out.members.size()) - candidate.first_member;
          if (1 + candidate.num_members >= options.min_num_pixels) {
            MeanPoint(ref, row, loaded, transforms, &out.members[candidate.first_member], candidate.num_members,
                      nullptr, &candidate);
            out.candidates.push_back(candidate);
          } else {
            out.members.resize(candidate.first_member);
          }
        }
      });

      phase_end(&stats.check_seconds);
      // Commit in pixel order: a neighbour pixel taken by an earlier point of this view is not used twice.
      for (size_t k = 0; k < rows.size(); ++k) {
        stats.num_valid_pixels += valid_per_row[k];
        const int row = row0 + static_cast<int>(k);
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
          const size_t visibility_begin = out_visibility.size();
          out_visibility.push_back(static_cast<uint32_t>(i));
          for (int m = 0; m < candidate.num_members; ++m) {
            std::vector<bool>& mask = *consumed[members[m].slot];
            if (mask[members[m].pixel]) continue;
            mask[members[m].pixel] = true;
            out_visibility.push_back(static_cast<uint32_t>(needed[members[m].slot]));
          }
          (*consumed[0])[static_cast<size_t>(row) * ref.width + candidate.col] = true;
          stats.num_fused_pixels += count;
          if (!options.bounding_box.isEmpty() && !options.bounding_box.contains(candidate.xyz.cast<double>())) {
            out_visibility.resize(visibility_begin);
            continue;
          }
          std::sort(out_visibility.begin() + visibility_begin, out_visibility.end());
          out_visibility_end.push_back(out_visibility.size());
          out_xyz.push_back(candidate.xyz);
          out_normal.push_back(candidate.normal);
          out_rgb.push_back(candidate.rgb);
        }
      }
      phase_end(&stats.commit_seconds);
    }
    ++stats.num_views;
    progress.Step(views[i].name + " (" + std::to_string(out_xyz.size()) + " points)");
  }

  std::vector<FusedPoint> points(out_xyz.size());
  pool.ParallelFor(points.size(), [&](size_t p, int) {
    points[p].xyz = out_xyz[p];
    points[p].normal = out_normal[p];
    points[p].rgb = out_rgb[p];
    const size_t begin = p == 0 ? 0 : out_visibility_end[p - 1];
    points[p].visibility.assign(out_visibility.begin() + begin, out_visibility.begin() + out_visibility_end[p]);
  });
  stats.num_points = points.size();
  stats.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (stats_out != nullptr) *stats_out = stats;
  return points;
}

}  // namespace fusion
}  // namespace mvs2
