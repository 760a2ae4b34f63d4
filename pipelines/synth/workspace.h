// A COLMAP dense workspace made from a rendered scene (`mvs2 synth`) with its exact depth and normal maps, or
// with the maps perturbed in known ways: the input of fusion tests and benchmarks, where the depth maps must
// be known exactly so that the fusion alone is measured.
#pragma once

#include <cstdint>
#include <string>

namespace mvs2 {

struct MapPerturbation {
  // Multiplicative Gaussian noise on every valid depth: d * (1 + relative_noise * N(0, 1)).
  double relative_noise = 0.0;
  // Fraction of valid pixels replaced by a depth drawn uniformly in [0.5, 2] x the view's median depth.
  double outlier_fraction = 0.0;
  // Draws the noise and the outliers.
  uint64_t seed = 1;
  // Normals of the perturbed maps: false keeps the exact normals (as from a method that estimates normals
  // jointly with depth, like COLMAP's patch match); true computes them from the perturbed depth by finite
  // differences, which per-pixel noise turns into random directions.
  bool normals_from_depth = false;
  bool Enabled() const { return relative_noise > 0 || outlier_fraction > 0; }
};

// Writes WORKSPACE/images and sparse (copies of SYNTH_DIR's), stereo/depth_maps/NAME.TYPE.bin and
// stereo/normal_maps/NAME.TYPE.bin from SYNTH_DIR/gt (perturbed as asked), and stereo/fusion.cfg listing every
// image. TYPE is "geometric" or "photometric".
void MakeWorkspaceFromSynth(const std::string& synth_dir, const std::string& workspace,
                            const MapPerturbation& perturbation = {}, const std::string& type = "geometric");

}  // namespace mvs2
