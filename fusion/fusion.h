// Depth-map fusion in the style of gipuma/fusibile: every valid pixel of every view is back-projected and
// checked against its neighbour views (relative depth, reprojection error, normal angle); a point is kept when
// enough views agree, as the mean of the agreeing 3D points, and the pixels it used are not fused again.
//
// Sees depth maps, cameras and images; never COLMAP files (pipelines/ loads those) and never torch.
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "core/image.h"
#include "core/map.h"
#include "core/point_cloud.h"
#include "core/view.h"

namespace mvs2 {
namespace fusion {

// One tile of a partition of space (tiled fusion, pipelines/stereo_fusion "--tile"). A point belongs to the tile
// whose core holds the world point of its reference pixel (the pixel whose check made it), so every point of the
// one-process fusion belongs to exactly one tile. A tile fuses, in the one-process order, the reference pixels
// whose world point lies in its region (the core grown by an overlap): those in the core are output, those in the
// overlap only consume their pixels as they would in the one process, so that the core's pixels find the same
// pixels taken. Reference pixels outside the region are skipped, and views that cannot see the region are never
// loaded, so the tile's memory follows the views that see it, not the scene.
struct FusionTile {
  bool active = false;
  // Half-open per axis, [core_min, core_max): the faces of the outer tiles are at infinity.
  Eigen::Vector3d core_min = Eigen::Vector3d::Zero(), core_max = Eigen::Vector3d::Zero();
  // Closed; contains the core.
  Eigen::Vector3d region_min = Eigen::Vector3d::Zero(), region_max = Eigen::Vector3d::Zero();

  bool InCore(const Eigen::Vector3d& p) const {
    return (p.array() >= core_min.array()).all() && (p.array() < core_max.array()).all();
  }
  bool InRegion(const Eigen::Vector3d& p) const {
    return (p.array() >= region_min.array()).all() && (p.array() <= region_max.array()).all();
  }
};

struct FusionOptions {
  // Minimum number of views that agree on a point, the reference view included. COLMAP's flag of the same
  // name counts the pixels of a cluster (default 5); gipuma's DTU setting of three agreeing views suits the
  // small neighbourhoods of MVS networks, hence the lower default.
  int min_num_pixels = 3;
  // Where fewer views could see a point than min_num_pixels asks for, ask only for those (and never fewer than
  // two). A neighbour could see a point unless the point falls outside it, a surface clearly in front of the
  // point (more than 2 x max_depth_error) hides it there, or its pixel there is already in a point. A missing
  // depth counts as seeing (a filtered, unreliable depth is no reason to trust a point more), and so does a
  // surface behind the point, so floating outliers still need min_num_pixels. Surfaces that only two views
  // see, at the edges of sparse captures or behind occluders, are kept instead of lost.
  bool adaptive_min_num_pixels = true;
  // Largest distance, in pixels of the reference view, between a pixel and the reprojection of the neighbour's
  // point (COLMAP's default).
  double max_reproj_error = 2.0;
  // Largest relative difference between the depth a point has in a neighbour and that neighbour's depth map
  // (COLMAP's default).
  double max_depth_error = 0.01;
  // Largest angle in degrees between the normals of two agreeing pixels (COLMAP's default). Applied only
  // where both views have a normal.
  double max_normal_error = 10.0;
  // Pixels where the image is flat and clipped are not fused: the 5 x 5 neighbourhood of grey values has a mean
  // within skip_clipped_margin of black or of white and a standard deviation of at most skip_flat_std grey
  // levels. Such pixels (black or white backdrops, sky, burnt-out highlights, deep shadow) carry no photometric
  // information, so their depth is a guess that becomes floating points. 0 for either disables; needs images.
  double skip_clipped_margin = 24.0;
  double skip_flat_std = 3.0;
  // Pixels whose confidence map value is below this are not fused (0 disables; needs confidence maps).
  float min_confidence = 0.0f;
  // Where fewer views agree on a point than min_num_pixels (after adaptive_min_num_pixels) asks for, two suffice
  // when the reference pixel and an agreeing neighbour pixel both have at least this confidence (0 disables).
  // The third view is a guard against the chance agreement of two wrong depths, which is most likely where the
  // network itself was unsure (flat, dark or repetitive regions); two confident views that agree are rarely both
  // wrong. Surfaces that only two views get right (grazing walls, the edges of a capture) are kept. Views
  // without a confidence map have no confident pixel.
  float two_view_min_confidence = 0.0f;
  // Points outside this box are dropped (an empty box, the default, keeps everything).
  Eigen::AlignedBox3d bounding_box;
  // Tiled fusion: only the points of this tile (FusionTile); inactive = the whole scene.
  FusionTile tile;
  // Views whose maps are kept in memory at once; 0 = the largest neighbourhood plus one. Maps are loaded per
  // neighbourhood, so memory does not grow with the number of views.
  int cache_size = 0;
  // Rows of the reference view checked together (bounds the memory of candidate points).
  int rows_per_block = 64;
  // -1 = all cores.
  int num_threads = -1;

  void Check() const;
};

// What the loader provides for one view. The depth map is required; the rest may be empty. Maps may be smaller
// than the camera's image (the camera is scaled to the depth map), the colour image may have either size.
struct ViewMaps {
  DepthMap depth;
  NormalMap normals;    // camera frame, facing the camera; empty: the normal test is skipped for this view
  RgbImage image;       // colours of the points; empty: black
  DepthMap confidence;  // used with min_confidence and two_view_min_confidence
  Mask mask;            // zero = never fused (user masks, occlusion masks); empty: everything allowed
};

// Loads the maps of view `index` (an index into the ViewSet). May be called from several threads at once,
// for different views.
using MapLoader = std::function<ViewMaps(int index)>;

struct FusionStats {
  size_t num_points = 0;
  size_t num_views = 0;            // reference views processed
  size_t num_valid_pixels = 0;     // pixels with a usable depth over all views
  size_t num_fused_pixels = 0;     // pixels that went into a point (reference and neighbours)
  size_t num_map_loads = 0;        // loader calls (>= num_views; more when the cache evicts)
  size_t max_cached_views = 0;
  size_t num_views_outside_tile = 0;  // views skipped because they cannot see the tile's region
  size_t num_overlap_points = 0;      // points of the tile's overlap: fused for their pixels, not output
  size_t num_two_view_points = 0;     // points kept because two confident views agree (two_view_min_confidence)
  double seconds = 0.0;
  // Where the time went: loading maps (loader and preparation), the parallel checks, the serial commits.
  double load_seconds = 0.0;
  double check_seconds = 0.0;
  double commit_seconds = 0.0;
};

// Fuses the views in order; each view is checked against `views[i].neighbors` (an empty list means every
// other view). Points carry the mean position, the normalised mean normal (world frame), the mean colour and
// the sorted indices of the agreeing views, in one flat PointCloud (no per-point allocations). Deterministic:
// the result depends neither on num_threads nor on rows_per_block or cache_size.
// With `keys`, point k's key is (view index << 32) | pixel of its reference pixel (row * map width + col):
// points come in increasing key order, so the tiles of a partition merge back into the one-process order.
PointCloud FuseDepthMaps(const ViewSet& views, const MapLoader& loader, const FusionOptions& options,
                         FusionStats* stats = nullptr, std::vector<uint64_t>* keys = nullptr);

}  // namespace fusion
}  // namespace mvs2
