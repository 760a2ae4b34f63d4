// `mvs2 patch_match_stereo`: fills a COLMAP dense workspace (as `colmap image_undistorter` makes it) with the
// MVS2 network's depth maps, exactly where `colmap patch_match_stereo` would write its own, so that
// `colmap stereo_fusion` and `mvs2 stereo_fusion` accept the result.
//
// Reads WORKSPACE/sparse, WORKSPACE/images/NAME, and WORKSPACE/stereo/patch-match.cfg when present (else our
// view selection, written there) or the file --config_path names. Writes, for every reference image:
//   stereo/depth_maps/NAME.photometric.bin   raw network depth
//   stereo/depth_maps/NAME.geometric.bin     after the cross-view consistency filter (0 = filtered out)
//   stereo/normal_maps/NAME.{photometric,geometric}.bin   from the depth, camera frame, facing the camera
//   stereo/confidence_maps/NAME.bin          probability mass around the estimate, [0, 1]
//   stereo/occlusion_maps/NAME.bin           1 where the pixel failed the cross-view check, else 0
//   stereo/consistency_graphs/NAME.geometric.bin   with --PatchMatchStereo.write_consistency_graph 1 (COLMAP's
//                                            format: colmap_plugin/consistency_graph.h)
// plus stereo/fusion.cfg. Every map has the size of the workspace image (or of its downscaled copy under
// max_image_size, as COLMAP does). All writes are atomic. stereo/mvs2_records/NAME.txt, written after a reference's
// maps, holds the keys of what made them (weights, planes, views, adaptation, camera, pose, depth range, sources,
// image and mask contents, filter settings): a rerun keeps the maps whose keys match and recomputes the others,
// saying how many.
//
// Every option of COLMAP 3.8's `colmap patch_match_stereo` is accepted (ColmapPatchMatchOptions): those that mean
// something to the network are honoured, the patch-match parameters are ignored with one warning each; the
// table is docs/PATCH_MATCH_STEREO.md.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "network/network_options.h"

namespace mvs2 {

// COLMAP 3.8's `colmap patch_match_stereo` options (src/exe/mvs.cc, src/mvs/patch_match.h) that mean something
// to the network, each as the user gave it, on the command line or in --project_path's file. One that is unset
// (or false) was not given and changes nothing, so a run without them is the run without COLMAP's options.
// COLMAP's defaults in brackets.
struct ColmapPatchMatchOptions {
  // --pmvs_option_name [option-all]: belongs to --workspace_format PMVS, which is not supported; a warning.
  std::optional<std::string> pmvs_option_name;
  // --config_path [""]: the patch-match.cfg to read instead of WORKSPACE/stereo/patch-match.cfg. It is read as
  // the user wrote it ("__auto__, N": our N best neighbours) and never written; it must exist.
  std::string config_path;
  // --PatchMatchStereo.gpu_index [-1]: "-1" keeps `device`; "K" runs the network on cuda:K (replacing `device`);
  // a list "K,L,..." (COLMAP: one thread per GPU) uses its first, with a warning.
  std::optional<std::string> gpu_index;
  // depth_min, depth_max [-1, -1]: both positive with depth_min < depth_max replace every view's depth range
  // (the planes the network sweeps); both -1 keep the ranges from the sparse model.
  std::optional<double> depth_min, depth_max;
  // filter [true]: false writes the geometric maps unfiltered: the photometric depth, occlusion 0.
  std::optional<bool> filter;
  // filter_min_triangulation_angle [3]: degrees; a source counts as consistent with a pixel only where the rays
  // from the two cameras to its point meet at least at this angle.
  std::optional<double> filter_min_triangulation_angle;
  // filter_min_num_consistent [2]: sources that must be consistent with a pixel for it to pass the geometric
  // filter (network::ConsistencyOptions::min_consistent_views; capped by a reference's sources, as COLMAP does).
  std::optional<int> filter_min_num_consistent;
  // filter_geom_consistency_max_cost [1]: largest forward-backward reprojection error in pixels
  // (ConsistencyOptions::pixel_tau); must be positive.
  std::optional<double> filter_geom_consistency_max_cost;
  // cache_size [32]: GB; the network's memory budget (PatchMatchStereoOptions::memory_budget_gb), unless that is
  // set too: the explicit MVS2 option wins, with a warning.
  std::optional<double> cache_size;
  // allow_missing_files [false]: an image whose file WORKSPACE/images/NAME is missing is skipped (in
  // PatchMatchStereoSummary::skipped) instead of an error, and a missing mask leaves its image unmasked.
  bool allow_missing_files = false;
  // write_consistency_graph [false]: also write stereo/consistency_graphs/NAME.geometric.bin, which sources
  // each pixel was consistent with, in COLMAP's format (needs geom_consistency).
  bool write_consistency_graph = false;
  // --random_seed [0]: the seed of test-time adaptation (--adapt_iters), which is what draws random numbers
  // here; inference is deterministic. Must not be negative.
  std::optional<int> random_seed;
  // Options given that mean nothing to the network, by name ("PatchMatchStereo.window_radius"): COLMAP's
  // patch-match parameters. No effect, one warning each.
  std::vector<std::string> ignored;
};

// Memory budget without --memory_budget_gb and --PatchMatchStereo.cache_size. At 1600x1200 (8 views, default
// preset) 2.5 warps 12 planes at once and the whole process peaked at 2.7 GiB resident, against 24 planes and
// 3.3-3.7 GiB with the 4 GB budget it replaced, in the same time (docs/BENCHMARKS.md, "Quality"); 640x480 and
// 800x600 views warp all their planes at once either way.
constexpr double kDefaultMemoryBudgetGb = 2.5;
// The score (the refinement's aggregated NCC of a pixel's final plane) below which refine_fallback_views refines
// a pixel again against further neighbours. On the rendered scenes of bench/run_quality_bench.sh, with two
// fallback views and 4 propagation sweeps, F at 1% (objects_ring / blocks_hemi / terrain_fwd) was 0.982 / 0.889 /
// 0.954 at 0.6, 0.982 / 0.894 / 0.955 at 0.7 and 0.982 / 0.892 / 0.958 at 0.8, with 20% more pixels refined
// again on blocks_hemi at 0.8 than at 0.7 (docs/BENCHMARKS.md, "Quality").
constexpr float kRefineFallbackBelow = 0.7f;

struct PatchMatchStereoOptions {
  std::string workspace_path;
  // Only "COLMAP" (any case, as COLMAP's --workspace_format) is supported; "PMVS" or anything else is an error.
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
  // The neighbours the geometric filter checks each reference against (network::SceneInferenceOptions::
  // filter_views): the first N of its neighbours, never fewer than its sources; 0 = its sources only; -1 = all
  // of them, as COLMAP checks against every source image of patch-match.cfg.
  int filter_views = 0;
  // Checkpoint; empty = the default weights (network/default_weights.h).
  std::string weights;
  std::string device = "cpu";
  int num_threads = -1;
  // Memory budget in GB for the network (feature cache, chunked cost volumes); <= 0 = no limit. Unset =
  // COLMAP's cache_size when given, else kDefaultMemoryBudgetGb.
  std::optional<double> memory_budget_gb;
  // Self-supervised fine-tuning steps on this scene's own view groups before predicting (0 = none).
  int adapt_iters = 0;
  // Photometric refinement of the network's depth at full resolution (network/depth_refinement.h) against this
  // many of the reference's best neighbours; 0 = off. The default is mvs2-pipeline's default preset's.
  int refine_views = 2;
  // The refinement's wide search (DepthRefinementOptions::wide_hypotheses): where the photos do not confirm the
  // network's depth, sweep this many depths over the view's range; 0 = off. Nothing without refine_views.
  int refine_wide = 48;
  // The refinement's patch-match propagation (DepthRefinementOptions::propagation_iterations): rounds in which
  // every pixel tries its neighbours' planes; 0 = off. Nothing without refine_views.
  int refine_propagation = 0;
  // Then, where the reference has further neighbours, a second refinement against the next this many of them
  // (after the first refine_views), of the pixels that the first one left unconfirmed: a textured window whose
  // final plane scores below kRefineFallbackBelow against the first sources (or that they do not see). Surfaces
  // that the best sources cannot see (occluded in them) get their depth from views that can. 0 = off. Nothing
  // without refine_views.
  int refine_fallback_views = 0;
  // After the propagation, a last local search around every plane it moved a pixel to
  // (DepthRefinementOptions::polish). Nothing without refine_propagation.
  bool refine_polish = false;
  // The refinement's bilateral NCC: sigma of its grey weight, 8-bit levels
  // (DepthRefinementOptions::bilateral_sigma_color); 0 = plain NCC.
  double refine_bilateral = 0.0;
  // The propagation's random refinement of the planes scoring under this (DepthRefinementOptions::
  // perturb_below); 0 = off.
  double refine_perturb = 0.0;
  // Masks of the workspace images, MASK_PATH/NAME.png as COLMAP's --StereoFusion.mask_path names them (zero =
  // excluded; resized with nearest neighbour to the map size): masked pixels get no depth and no confidence in
  // the maps computed by this run, so the geometric pass and fusion never see them. A missing mask is an error
  // naming the file (allow_missing_files: the image stays unmasked, with a warning). Empty = no masks.
  std::string mask_path;
  // COLMAP's own options, as given.
  ColmapPatchMatchOptions colmap;
  // A chunk of the references (docs/PATCH_MATCH_STEREO.md, "Chunks"): only these references' maps are computed
  // and written, the rest of the workspace is read as needed; at most one of the two. `image_list`: a file with
  // one image name per line (blank lines and lines starting with '#' skipped). `image_range` "A:B": the
  // references A..B-1 (0-based) in the order of stereo/fusion.cfg (the model's file order, images without a
  // neighbour left out); B past the end means up to the last, A past it nothing. Chunks never write another
  // chunk's files, so they may run at once on a shared filesystem. The geometric pass of a chunk reads its sources' photometric maps:
  // those of sources outside the chunk must already be there (run every chunk with geom_consistency false
  // first, as COLMAP's run-colmap-geometric.sh runs its two passes), else the run stops naming them.
  std::string image_list;
  std::string image_range;
  // Recompute every map even when it exists.
  bool overwrite = false;
  // Progress lines to stdout.
  bool verbose = true;

  // Throws naming the option and its value.
  void Check() const;
};

// What the options come to for the network, and a line for each option given that has no effect (or not the
// one COLMAP's has). Every warning starts with "--OPTION".
struct PatchMatchStereoSettings {
  std::string device;
  double memory_budget_gb = kDefaultMemoryBudgetGb;
  network::ConsistencyOptions consistency;  // of the geometric pass
  // Both > 0: every view's depth range; 0: the sparse model's.
  double depth_min = 0.0, depth_max = 0.0;
  std::optional<uint64_t> adapt_seed;  // unset: network::AdaptationOptions' own
  std::vector<std::string> warnings;
};

// Checks the options and maps them, COLMAP's included, onto the network's settings; throws as Check().
PatchMatchStereoSettings ResolvePatchMatchStereoOptions(const PatchMatchStereoOptions& options);

struct PatchMatchStereoSummary {
  int num_images = 0;                 // references processed (including resumed ones); of the chunk, if one
  int num_workspace_references = 0;   // references of the whole workspace (what stereo/fusion.cfg lists)
  int num_resumed = 0;                // references whose maps already existed, from the same inputs and options
  int num_stale = 0;                  // references whose maps existed but came from other inputs or options
  std::vector<std::string> skipped;   // "NAME: reason" (no neighbours, missing image file, ...)
  // Each printed as "patch_match_stereo: warning: LINE": the settings' warnings, images left unmasked, ...
  std::vector<std::string> warnings;
  double seconds = 0.0;
  double adapt_seconds = 0.0;
  double peak_memory_gb = 0.0;
};

PatchMatchStereoSummary RunPatchMatchStereo(const PatchMatchStereoOptions& options);

// "A:B" of --image_range into [A, B); throws naming the text unless 0 <= A < B.
std::pair<int, int> ParseImageRange(const std::string& text);

}  // namespace mvs2
