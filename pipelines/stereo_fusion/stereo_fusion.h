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
#include <vector>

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

  void Check() const;
};

struct StereoFusionSummary {
  fusion::FusionStats stats;
  size_t num_images = 0;                     // fused
  std::vector<std::string> skipped;          // "NAME: reason"
  size_t num_points_before_filters = 0;
  size_t num_points = 0;                     // written
  std::string output_path;
};

StereoFusionSummary RunStereoFusion(const StereoFusionOptions& options);

// A box file as COLMAP's --bbox_path reads it: "min_x min_y min_z max_x max_y max_z" (any whitespace). Throws one
// line naming the file when it cannot be read, holds fewer than six numbers or its minimum exceeds its maximum.
Eigen::AlignedBox3d ReadBoundingBox(const std::string& path);

}  // namespace mvs2
