#include "pipelines/pipeline/presets.h"

#include "core/error.h"

namespace mvs2 {

QualityPreset GetQualityPreset(const std::string& name) {
  QualityPreset preset;
  preset.name = name;
  // Sources: the weights' own group size (num_views 0). D: on the held-out scenes of bench/run_depth_bench.sh
  // (sources 2) the shipped weights, trained at D = 48, score Abs Rel 0.076 / 0.065 / 0.061 / 0.064 at D = 48 /
  // 64 / 96 / 128, and 4 sources instead of 2 nearly double the error (docs/BENCHMARKS.md, "Depth").
  // Refinement (network/depth_refinement.h) and the fusion's 30 degrees of normal error: measured on the rendered
  // scenes and the Middlebury rings of bench/run_quality_bench.sh (docs/BENCHMARKS.md, "Quality"). The normals of
  // these maps come from their depth, noisier than those colmap's patch match estimates, which its default of 10
  // degrees is made for, and noisier still after the per-pixel refinement: 20 kept 1.8-2.2x the points of 10 on
  // the Middlebury rings at the same fraction in their boxes, and 30 another 9-10% (temple) and 16-17% (dino)
  // over 20, at the same fractions, with every rendered scene's F at 1% within 0.001.
  preset.fusion.max_normal_error = 30.0;
  // Two views that agree suffice where both pixels have network confidence 0.7 (FusionOptions'
  // two_view_min_confidence): on the same maps it kept 1.7x (temple) and 2.5x (dino) the points inside the
  // Middlebury boxes at the same fraction (97.1% and 99.9%), and raised every rendered scene's F-score at 1%; a
  // plain min_num_pixels 2 raises recall more but puts only 94% of temple's points in its box, and thresholds of
  // 0.3 / 0.5 / 0.9 gave 95.5% / 96.4% / 97.6% there (docs/BENCHMARKS.md, "Quality").
  preset.fusion.two_view_min_confidence = 0.7f;
  // The geometric filter against every neighbour of the view selection (up to 10), not only the network's two
  // sources, as colmap checks against every source image: on blocks_hemi 2.7% of the truth was right in two
  // views that are not each other's sources, and dropped from both. With the default preset's other settings F
  // at 1% on the rendered scenes (objects_ring / blocks_hemi / terrain_fwd) 0.982 / 0.894 / 0.955 -> 0.983 /
  // 0.909 / 0.972 (terrain_fwd's precision 0.990 -> 0.978, recall 0.922 -> 0.966), templeSparseRing 192.5 k ->
  // 193.8 k points inside its box (97.1% both), dinoSparseRing 275.7 k -> 277.8 k (docs/BENCHMARKS.md,
  // "Quality").
  preset.filter_views = -1;
  // The refinement's bilateral NCC (network/depth_refinement.h) at a grey sigma of 80 levels: at the default
  // preset's other settings F at 1% 0.982 / 0.894 / 0.955 -> 0.983 / 0.899 / 0.957 and at 0.2% 0.919 / 0.719 /
  // 0.397 -> 0.926 / 0.734 / 0.405, temple 192.5 k -> 195.3 k inside (97.1% -> 97.2%), dino 275.7 k -> 276.3 k,
  // for 0.01-0.07 s more per view. Colmap's 51 (0.2 of the range) scored the rendered scenes as well (0.2%:
  // 0.929 / 0.739 / 0.408) but cost dino 1.5% of its points (271.6 k); 20 lost blocks_hemi 0.009 at 1%. Both
  // together: 0.985 / 0.917 / 0.972, temple 197.2 k (97.2%), dino 278.1 k.
  preset.refine_bilateral = 80.0;
  // Propagation sweeps of the refinement (1 / 2 / 4 when they came in; fast 2, default 4, high 6 since): F at 1%
  // on the rendered scenes of the quality bench (objects_ring / blocks_hemi / terrain_fwd) 0.842 / 0.488 / 0.779
  // -> 0.897 / 0.531 / 0.854 (fast), 0.939 /
  // 0.578 / 0.902 -> 0.974 / 0.799 / 0.948 (default), 0.956 / 0.718 / 0.914 -> 0.980 / 0.889 / 0.955 (high),
  // temple 122 / 131 / 132 k -> 148 / 183 / 189 k points inside its box at 97.4-97.6%. One sweep at default
  // gave blocks_hemi 0.740; a second one at fast brings it within 0.1 s per view of default; high's four were
  // not compared with fewer (docs/BENCHMARKS.md, "Quality").
  if (name == "fast") {
    preset.max_image_size = 800;
    // 96 planes and the local refinement against two views (then without a wide search): on templeSparseRing
    // 97.2% of the points in its box (110.7 k inside) against 96.1% (100.3 k) with 64 planes and one view, dino
    // 172.7 k inside against 133.9 k, for about 0.1 s more per 640x480 view (docs/BENCHMARKS.md, "Quality"); 64
    // planes saved only 0.04 s per view once the U-Net's transposed convs ran through oneDNN.
    preset.num_depths = 96;
    preset.num_views = 0;
    preset.refine_views = 2;
    // A wide search of 16 depths (none before 2026-12-22): with the propagation's single sweep F at 1% on the
    // rendered scenes 0.906 / 0.536 / 0.854 -> 0.952 / 0.623 / 0.925, templeSparseRing 149.7 k -> 159.2 k points
    // inside its box (97.6% -> 97.2%), for 0.06 s more per view there; 32 depths gave 0.975 / 0.737 / 0.937 for
    // 0.04 s more again, within 0.06 s per view of default (docs/BENCHMARKS.md, "Quality").
    preset.refine_wide = 16;
    // Two propagation sweeps and no fallback to further views (were 1 sweep and a fallback of 2, the fallback
    // since earlier on 2026-12-24): with the bilateral score and the filter against every neighbour, F at 1% on
    // the rendered scenes 0.975 / 0.741 / 0.964 -> 0.979 / 0.740 / 0.964 and at 0.2% 0.863 / 0.502 / 0.397 ->
    // 0.900 / 0.524 / 0.400, templeSparseRing 162.9 k -> 182.8 k points inside its box (97.1% -> 97.2%),
    // dinoSparseRing 242.2 k -> 265.8 k, in about the same time (0.81-0.91 s per view on the rendered scenes
    // against 0.78-0.99; temple 0.64 against 0.66). Two sweeps without the wide search: blocks_hemi 0.648
    // (docs/BENCHMARKS.md, "Quality").
    preset.refine_propagation = 2;
    preset.refine_fallback_views = 0;
    preset.fusion.min_num_pixels = 3;
  } else if (name == "default") {
    preset.max_image_size = 1600;
    preset.num_depths = 96;
    preset.num_views = 0;
    preset.refine_views = 2;
    preset.refine_wide = 48;
    // The pixels the two best neighbours leave unconfirmed refined again against the next two, and 4 sweeps
    // (were none and 2): F at 1% on the rendered scenes 0.982 / 0.852 / 0.948 -> 0.982 / 0.894 / 0.955,
    // templeSparseRing 186.0 k -> 192.5 k points inside its box (97.2% -> 97.1%), dinoSparseRing 267.6 k ->
    // 275.7 k, for 0.15-0.20 s more per view on the rendered scenes. On blocks_hemi 11% of the surface's pixels
    // were seen by other views but by neither of the two best (3.6% of them within 1% of the truth before the
    // fallback, 51.9% after). Each alone: 4 sweeps 0.982 / 0.874 / 0.952, the fallback with 2 sweeps 0.981 /
    // 0.882 / 0.954; a third refinement view (the better two of three everywhere) 0.977 / 0.853 / 0.951, slower
    // (docs/BENCHMARKS.md, "Quality").
    preset.refine_propagation = 4;
    preset.refine_fallback_views = 2;
    preset.fusion.min_num_pixels = 3;
  } else if (name == "high") {
    preset.max_image_size = 2400;
    preset.num_depths = 128;
    preset.num_views = 0;
    // Two views and a fallback of four more, 6 sweeps (were 4 views, the better two of them everywhere, and 4
    // sweeps): F at 1% on the rendered scenes 0.980 / 0.889 / 0.955 -> 0.982 / 0.900 / 0.956, at or above
    // default's on each, in 1.2-1.7 s per view. Four views with a fallback of two and 6 sweeps gave 0.979 /
    // 0.890 / 0.959, two and two 0.982 / 0.902 / 0.954 (docs/BENCHMARKS.md, "Quality").
    preset.refine_views = 2;
    preset.refine_wide = 96;
    preset.refine_propagation = 6;
    preset.refine_fallback_views = 4;
    // The propagation's random refinement of the planes scoring under NCC 0.95 (--refine_perturb; none before
    // 2026-12-24): F at 1% on the rendered scenes 0.986 / 0.921 / 0.977 -> 0.988 / 0.937 / 0.978 and at 0.2%
    // 0.930 / 0.780 / 0.425 -> 0.932 / 0.818 / 0.426, temple 193.0 k -> 195.0 k points inside its box, dino 280.2 k
    // -> 282.3 k. At the default preset it gave 0.986 / 0.928 / 0.973 at 1% (0.985 / 0.917 / 0.972 without),
    // temple 198.5 k, dino 279.3 k, but for 0.09-0.18 s more per view on the rendered scenes, where default is
    // over its second per view already (docs/BENCHMARKS.md, "Quality").
    preset.refine_perturb = 0.95;
    // Not the polish (--refine_polish): on the rendered scenes 0.982 / 0.900 / 0.956 -> 0.984 / 0.904 / 0.958 at
    // 1%, and templeSparseRing 189.8 k -> 195.5 k points inside its box, but dinoSparseRing 279.4 k -> 243.1 k,
    // with 20% fewer pixels fused: on its weak texture the per-pixel moves are noise (docs/BENCHMARKS.md,
    // "Quality").
    preset.fusion.min_num_pixels = 3;
  } else {
    MVS2_THROW("--quality must be fast, default or high, got '" << name << "'");
  }
  return preset;
}

}  // namespace mvs2
