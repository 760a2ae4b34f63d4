// `mvs2 stereo_fusion`: fuses the depth maps of a COLMAP dense workspace into fused.ply + fused.ply.vis,
// where `colmap stereo_fusion` would, with the gipuma-style fusion of fusion/.
//
// Reads WORKSPACE/sparse (cameras, poses, and the shared points that choose each image's neighbours),
// stereo/fusion.cfg (the images to fuse; every image of the model when absent), images/NAME,
// stereo/depth_maps/NAME.TYPE.bin, stereo/normal_maps/NAME.TYPE.bin (normals are computed from the depth
// when the file is missing), and when asked for, stereo/confidence_maps/NAME.bin and
// stereo/occlusion_maps/NAME.bin (same map format; occlusion > 0.5 = occluded) and MASK_PATH/NAME.png.
#pragma once

#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "fusion/fusion.h"
#include "fusion/point_filters.h"

namespace mvs2 {

struct StereoFusionOptions {
  std::string workspace_path;
  // Where fused.ply goes (and fused.ply.vis beside it); empty = WORKSPACE/fused.ply.
  std::string output_path;
  // "geometric" (after cross-view consistency) or "photometric" (raw), as COLMAP's --input_type.
  std::string input_type = "geometric";
  // Folder of masks MASK_PATH/NAME.png (zero = excluded), as COLMAP's --StereoFusion.mask_path; empty = none.
  std::string mask_path;
  // File with "min_x min_y min_z max_x max_y max_z", as COLMAP's --bbox_path; empty = no box.
  std::string bbox_path;
  // Neighbours checked per image: those sharing the most sparse points, as COLMAP's check_num_images.
  int check_num_images = 50;
  // Skip pixels that stereo/occlusion_maps/NAME.bin marks as occluded (when the file exists).
  bool use_occlusion_maps = true;
  fusion::FusionOptions fusion;
  fusion::PointFilterOptions filters;
  // Tiled fusion ("--tile I/N", docs/PIPELINE.md "Chunks and tiles"): only tile `tile_index` (1..num_tiles) of
  // the partition of the scene's box (TilePartition); 0 = the whole scene. A tile writes its points unfiltered
  // to output_path (default WORKSPACE/fusion_tiles/tile-I-of-N.ply, with .vis), their keys (PATH.keys) and,
  // last, its record (PATH.tile); RunMergeFusion joins the N tiles and applies the filters.
  int tile_index = 0;
  int num_tiles = 0;
  // Scene units the region of a tile reaches past its core; < 0 = TilePartition's automatic overlap.
  double tile_overlap = -1.0;

  void Check() const;
};

// The partition of space behind --tile I/N: a grid of num_tiles cells over the scene's box (the 1st to 99th
// percentile of the sparse points per axis), each axis cut into dims[k] equal parts, the axes with the longest
// cells cut first (prime factors of N, largest first); the outer faces of the outer cells are at infinity, so
// every point belongs to exactly one tile. Tile I (1-based) is cell I-1, x fastest.
struct TilePartition {
  Eigen::Vector3d box_min = Eigen::Vector3d::Zero(), box_max = Eigen::Vector3d::Zero();
  int dims[3] = {1, 1, 1};
  int num_tiles = 1;
  // Tile `index` (1..num_tiles) with its core grown by `overlap` on every side.
  fusion::FusionTile Tile(int index, double overlap) const;
};
TilePartition MakeTilePartition(const std::vector<Eigen::Vector3d>& sparse_points, int num_tiles);

// "I/N" into {I, N}; throws naming the text unless 1 <= I <= N.
std::pair<int, int> ParseTile(const std::string& text);

// WORKSPACE/fusion_tiles/tile-I-of-N.ply, the default output of a tile (its keys and record: PLY.keys, PLY.tile).
std::string TilePlyPath(const std::string& workspace, int index, int num_tiles);

struct StereoFusionSummary {
  fusion::FusionStats stats;
  size_t num_images = 0;                     // fused
  std::vector<std::string> skipped;          // "NAME: reason"
  size_t num_points_before_filters = 0;
  size_t num_points = 0;                     // written
  std::string output_path;
  fusion::FusionTile tile;                   // active for a tile
  double tile_overlap = 0.0;
};

StereoFusionSummary RunStereoFusion(const StereoFusionOptions& options);

// `mvs2 merge_fusion`: the tiles of one partition (the same N, options and inputs, as their records say) into
// one fused.ply + .vis, in the one-process order (by the reference pixels' keys), then the filters. A missing
// tile, a tile of another partition or run, or a point in two tiles is an error naming the file.
struct MergeFusionOptions {
  std::string workspace_path;
  std::string input_path;   // folder of tile-I-of-N.ply files; empty = WORKSPACE/fusion_tiles
  std::string output_path;  // empty = WORKSPACE/fused.ply
  int num_tiles = 0;        // 0 = the N of the tiles found (there must be one)
  fusion::PointFilterOptions filters;
};

struct MergeFusionSummary {
  int num_tiles = 0;
  size_t num_points_before_filters = 0;
  size_t num_points = 0;
  std::string output_path;
  double seconds = 0.0;
};

MergeFusionSummary RunMergeFusion(const MergeFusionOptions& options);

// A box file as COLMAP's --bbox_path reads it: "min_x min_y min_z max_x max_y max_z" (any whitespace). Throws one
// line naming the file when it cannot be read, holds fewer than six numbers or its minimum exceeds its maximum.
Eigen::AlignedBox3d ReadBoundingBox(const std::string& path);

}  // namespace mvs2
