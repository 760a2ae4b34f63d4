// `mvs2 patch_match_stereo`: fills a COLMAP dense workspace (as `colmap image_undistorter` makes it) with the
// MVS2 network's depth maps, exactly where `colmap patch_match_stereo` would write its own, so that
// `colmap stereo_fusion` and `mvs2 stereo_fusion` accept the result.
//
// Reads WORKSPACE/sparse, WORKSPACE/images/NAME, and WORKSPACE/stereo/patch-match.cfg when present (else our
// view selection, written there). Writes, for every reference image:
//   stereo/depth_maps/NAME.photometric.bin   raw network depth
//   stereo/depth_maps/NAME.geometric.bin     after the cross-view consistency filter (0 = filtered out)
//   stereo/normal_maps/NAME.{photometric,geometric}.bin   from the depth, camera frame, facing the camera
//   stereo/confidence_maps/NAME.bin          probability mass around the estimate, [0, 1]
//   stereo/occlusion_maps/NAME.bin           1 where the pixel failed the cross-view check, else 0
// plus stereo/fusion.cfg. Every map has the size of the workspace image (or of its downscaled copy under
// max_image_size, as COLMAP does). All writes are atomic; a rerun skips references whose maps all exist.
#pragma once

#include <string>
#include <vector>

namespace mvs2 {

struct PatchMatchStereoOptions {
  std::string workspace_path;
  // Only "COLMAP" is supported (as COLMAP's --workspace_format); anything else is an error naming it.
  std::string workspace_format = "COLMAP";
  // Largest image side the network sees; larger images are downscaled (intrinsics scaled), -1 = as they are.
  int max_image_size = -1;
  // Write the geometric maps (cross-view consistency); false writes only the photometric ones.
  bool geom_consistency = true;
  // Depth planes; 0 = the checkpoint's.
  int num_depths = 0;
  // Source views per reference (its best neighbours from the view selection / patch-match.cfg); 0 = the
  // checkpoint's group size minus one (2 for the shipped weights, which more sources make worse).
  int num_views = 0;
  // Checkpoint; empty = the default weights (network/default_weights.h).
  std::string weights;
  std::string device = "cpu";
  int num_threads = -1;
  // Memory budget in GB for the network (feature cache, chunked cost volumes); <= 0 = no limit.
  double memory_budget_gb = 4.0;
  // Self-supervised fine-tuning steps on this scene's own view groups before predicting (0 = none).
  int adapt_iters = 0;
  // Recompute every map even when it exists.
  bool overwrite = false;
  // Progress lines to stdout.
  bool verbose = true;

  void Check() const;
};

struct PatchMatchStereoSummary {
  int num_images = 0;                 // references processed (including resumed ones)
  int num_resumed = 0;                // references whose maps already existed
  std::vector<std::string> skipped;   // "NAME: reason" (no neighbours, ...)
  double seconds = 0.0;
  double adapt_seconds = 0.0;
  double peak_memory_gb = 0.0;
};

PatchMatchStereoSummary RunPatchMatchStereo(const PatchMatchStereoOptions& options);

}  // namespace mvs2
