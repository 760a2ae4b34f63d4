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

// Loads views on demand and keeps at most `capacity` of them (least recently used evicted), plus the
// consumed-pixel masks of every view, which outlive the maps.
class ViewCache {
 public:
  ViewCache(const ViewSet& views, const MapLoader& loader, const FusionOptions& options)
      : views_(views), loader_(loader), options_(options), consumed_(views.size()) {}

  // Makes all of `indices` resident and returns them in the same order.
  std::vector<const LoadedView*> Acquire(const std::vector<int>& indices, size_t capacity, FusionStats* stats) {
    for (int index : indices) Touch(index, stats);
    // Evict the least recently used views that are not needed now.
    while (resident_.size() > capacity) {
      auto victim = std::find_if(lru_.rbegin(), lru_.rend(), [&](int v) {
        return std::find(indices.begin(), indices.end(), v) == indices.end();
      });
      if (victim == lru_.rend()) break;
      const int v = *victim;
      lru_.erase(std::next(victim).base());
      resident_.erase(v);
    }
    stats->max_cached_views = std::max(stats->max_cached_views, resident_.size());
    std::vector<const LoadedView*> out;
    for (int index : indices) out.push_back(resident_.at(index).get());
    return out;
  }

  std::vector<bool>& consumed(int index) { return consumed_[index]; }

 private:
  void Touch(int index, FusionStats* stats) {
    lru_.remove(index);
    lru_.push_front(index);
    if (resident_.count(index)) return;
    auto loaded = std::make_unique<LoadedView>();
    loaded->maps = loader_(index);
    ++stats->num_map_loads;
    const View& view = views_[index];
    const ViewMaps& maps = loaded->maps;
    MVS2_CHECK(!maps.depth.empty(), "image '" << view.name << "': no depth map to fuse");
    loaded->width = maps.depth.width();
    loaded->height = maps.depth.height();
    auto check_size = [&](int w, int h, const char* what) {
      MVS2_CHECK(w == loaded->width && h == loaded->height,
                 "image '" << view.name << "': " << what << " is " << w << "x" << h << " but the depth map is "
                           << loaded->width << "x" << loaded->height);
    };
    if (!maps.normals.empty()) check_size(maps.normals.width(), maps.normals.height(), "the normal map");
    if (!maps.confidence.empty()) check_size(maps.confidence.width(), maps.confidence.height(), "the confidence map");
    MVS2_CHECK(options_.min_confidence <= 0 || !maps.confidence.empty(),
               "image '" << view.name << "': min_confidence is set but there is no confidence map");
    loaded->camera = CameraForMap(view.camera, loaded->width, loaded->height);
    loaded->R = view.pose.R();
    loaded->t = view.pose.t;
    std::vector<bool>& consumed = consumed_[index];
    if (consumed.empty()) consumed.assign(static_cast<size_t>(loaded->width) * loaded->height, false);
    MVS2_CHECK_EQ(consumed.size(), static_cast<size_t>(loaded->width) * loaded->height,
                  "image '" << view.name << "': the depth map changed size between loads");
    resident_[index] = std::move(loaded);
  }

  const ViewSet& views_;
  const MapLoader& loader_;
  const FusionOptions& options_;
  std::map<int, std::unique_ptr<LoadedView>> resident_;
  std::list<int> lru_;
  std::vector<std::vector<bool>> consumed_;
};

// Whether a pixel may be fused at all: valid depth, allowed by the mask, confident enough.
bool Usable(const LoadedView& v, int row, int col, float min_confidence) {
  if (!v.maps.depth.IsValid(row, col)) return false;
  if (!v.maps.mask.empty() && *SampleAtMapPixel(v.maps.mask, row, col, v.width, v.height) == 0) return false;
  if (min_confidence > 0 && v.maps.confidence.at(row, col) < min_confidence) return false;
  return true;
}

Eigen::Vector3d WorldPoint(const LoadedView& v, int row, int col) {
  return v.R.transpose() * (BackProjectPixel(v.camera, v.maps.depth, row, col) - v.t);
}

// World-frame normal of a pixel, or zero when the view has none there.
Eigen::Vector3d WorldNormal(const LoadedView& v, int row, int col) {
  if (v.maps.normals.empty() || !v.maps.normals.IsValid(row, col)) return Eigen::Vector3d::Zero();
  return (v.R.transpose() * v.maps.normals.normal(row, col).cast<double>()).normalized();
}

// One neighbour pixel that agrees with a reference pixel.
struct Member {
  int slot = 0;    // position in the reference's neighbour list
  int pixel = 0;   // row * width + col in that neighbour
  Eigen::Vector3f xyz;
  Eigen::Vector3f normal;
  Eigen::Vector3f rgb;
};

struct Candidate {
  int col = 0;
  int first_member = 0;  // range in the row's member list
  int num_members = 0;
  Eigen::Vector3f xyz;
  Eigen::Vector3f normal;
  Eigen::Vector3f rgb;
};

struct RowCandidates {
  std::vector<Candidate> candidates;
  std::vector<Member> members;
};

Eigen::Vector3f ColorAt(const LoadedView& v, int row, int col) {
  if (v.maps.image.empty()) return Eigen::Vector3f::Zero();
  const uint8_t* rgb = SampleAtMapPixel(v.maps.image, row, col, v.width, v.height);
  return Eigen::Vector3f(rgb[0], rgb[1], rgb[2]);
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
  const int num_threads = EffectiveNumThreads(options.num_threads);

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

  ViewCache cache(views, loader, options);
  std::vector<FusedPoint> points;
  Progress progress("fusion", views.size());
  ThreadPool pool(num_threads);

  for (size_t i = 0; i < views.size(); ++i) {
    std::vector<int> needed = {static_cast<int>(i)};
    needed.insert(needed.end(), neighbor_lists[i].begin(), neighbor_lists[i].end());
    const std::vector<const LoadedView*> loaded = cache.Acquire(needed, std::max(capacity, needed.size()), &stats);
    const LoadedView& ref = *loaded[0];
    std::vector<std::vector<bool>*> consumed;
    for (int index : needed) consumed.push_back(&cache.consumed(index));
    const std::vector<bool>& ref_consumed = *consumed[0];

    for (int row0 = 0; row0 < ref.height; row0 += options.rows_per_block) {
      const int row1 = std::min(ref.height, row0 + options.rows_per_block);
      std::vector<RowCandidates> rows(row1 - row0);
      std::vector<size_t> valid_per_row(rows.size(), 0);
      // Candidates of each row in parallel: read-only on the maps and the consumed masks.
      pool.ParallelFor(rows.size(), [&](size_t k, int) {
        const int row = row0 + static_cast<int>(k);
        RowCandidates& out = rows[k];
        for (int col = 0; col < ref.width; ++col) {
          if (ref_consumed[static_cast<size_t>(row) * ref.width + col]) continue;
          if (!Usable(ref, row, col, options.min_confidence)) continue;
          ++valid_per_row[k];
          const Eigen::Vector3d X = WorldPoint(ref, row, col);
          const Eigen::Vector3d ref_normal = WorldNormal(ref, row, col);
          const Eigen::Vector2d ref_pixel(col + 0.5, row + 0.5);
          Candidate candidate;
          candidate.col = col;
          candidate.first_member = static_cast<int>(out.members.size());
          candidate.xyz = X.cast<float>();
          candidate.normal = ref_normal.cast<float>();
          candidate.rgb = ColorAt(ref, row, col);
          for (size_t s = 1; s < loaded.size(); ++s) {
            const LoadedView& nb = *loaded[s];
            const Eigen::Vector3d Xj_cam = nb.R * X + nb.t;
            if (Xj_cam.z() <= 0) continue;
            const Eigen::Vector2d uv = nb.camera.project(Xj_cam);
            const int c = static_cast<int>(std::floor(uv.x())), r = static_cast<int>(std::floor(uv.y()));
            if (c < 0 || r < 0 || c >= nb.width || r >= nb.height) continue;
            const int pixel = r * nb.width + c;
            if ((*consumed[s])[pixel] || !Usable(nb, r, c, options.min_confidence)) continue;
            const double dj = nb.maps.depth.at(r, c);
            if (std::abs(Xj_cam.z() - dj) > options.max_depth_error * dj) continue;
            const Eigen::Vector3d Xj = WorldPoint(nb, r, c);
            const Eigen::Vector3d back = ref.R * Xj + ref.t;
            if (back.z() <= 0 || (ref.camera.project(back) - ref_pixel).squaredNorm() > max_reproj_sq) continue;
            const Eigen::Vector3d nj = WorldNormal(nb, r, c);
            if (ref_normal.squaredNorm() > 0 && nj.squaredNorm() > 0 && ref_normal.dot(nj) < cos_max_normal) continue;
            out.members.push_back({static_cast<int>(s), pixel, Xj.cast<float>(), nj.cast<float>(), ColorAt(nb, r, c)});
          }
          candidate.num_members = static_cast<int>(out.members.size()) - candidate.first_member;
          if (1 + candidate.num_members >= options.min_num_pixels) {
            out.candidates.push_back(candidate);
          } else {
            out.members.resize(candidate.first_member);
          }
        }
      });

      // Commit in pixel order: a neighbour pixel taken by an earlier point of this view is not used twice.
      for (size_t k = 0; k < rows.size(); ++k) {
        stats.num_valid_pixels += valid_per_row[k];
        const int row = row0 + static_cast<int>(k);
        for (const Candidate& candidate : rows[k].candidates) {
          Eigen::Vector3d xyz = candidate.xyz.cast<double>();
          Eigen::Vector3d normal = candidate.normal.cast<double>();
          Eigen::Vector3d rgb = candidate.rgb.cast<double>();
          std::vector<uint32_t> visibility = {static_cast<uint32_t>(i)};
          std::vector<const Member*> used;
          for (int m = 0; m < candidate.num_members; ++m) {
            const Member& member = rows[k].members[candidate.first_member + m];
            if ((*consumed[member.slot])[member.pixel]) continue;
            used.push_back(&member);
          }
          const int count = 1 + static_cast<int>(used.size());
          if (count < options.min_num_pixels) continue;
          for (const Member* member : used) {
            xyz += member->xyz.cast<double>();
            normal += member->normal.cast<double>();
            rgb += member->rgb.cast<double>();
            visibility.push_back(static_cast<uint32_t>(needed[member->slot]));
            (*consumed[member->slot])[member->pixel] = true;
          }
          (*consumed[0])[static_cast<size_t>(row) * ref.width + candidate.col] = true;
          stats.num_fused_pixels += count;
          xyz /= count;
          if (!options.bounding_box.isEmpty() && !options.bounding_box.contains(xyz)) continue;
          FusedPoint point;
          point.xyz = xyz.cast<float>();
          if (normal.norm() > 0) point.normal = normal.normalized().cast<float>();
          rgb /= count;
          for (int ch = 0; ch < 3; ++ch) point.rgb[ch] = static_cast<uint8_t>(std::lround(std::clamp(rgb[ch], 0.0, 255.0)));
          std::sort(visibility.begin(), visibility.end());
          visibility.erase(std::unique(visibility.begin(), visibility.end()), visibility.end());
          point.visibility = std::move(visibility);
          points.push_back(std::move(point));
        }
      }
    }
    ++stats.num_views;
    progress.Step(views[i].name + " (" + std::to_string(points.size()) + " points)");
  }
  stats.num_points = points.size();
  stats.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (stats_out != nullptr) *stats_out = stats;
  return points;
}

}  // namespace fusion
}  // namespace mvs2
