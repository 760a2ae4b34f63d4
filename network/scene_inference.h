// Scene-wide network inference, torch-free: every view of a ViewSet is the reference once with its best
// `num_views` neighbours as sources. Images come from a callback, so the scene is streamed view by view and
// memory does not grow with the number of images:
//   - the features of each image are computed once and kept in an LRU cache bounded by bytes (an evicted
//     image is recomputed when a later reference needs it; the result is the same, features are computed
//     one image at a time either way);
//   - the cost volume's warp and variance run over chunks of depth planes when the whole volume would exceed
//     the memory budget (the 3D U-Net needs all D planes at once, so its share is estimated and reserved);
//   - the geometric (cross-view consistency) filter is a second pass over the raw depths, read back through
//     a callback one neighbourhood at a time.
// The output for the same input and thread count is deterministic. Maps follow core's dense-map convention.
#pragma once

#include <cstdint>
#include <functional>
#include <iosfwd>
#include <memory>
#include <string>
#include <vector>

#include "core/image.h"
#include "core/map.h"
#include "core/view.h"
#include "network/network_options.h"

namespace mvs2 {
namespace network {

struct SceneInferenceOptions {
  // Checkpoint to load (network/checkpoint.h); required.
  std::string checkpoint_path;
  // "cpu", "cuda" or "cuda:K"; CUDA without a usable device is an error.
  std::string device = "cpu";
  // LibTorch intra-op threads; -1 = all cores.
  int num_threads = -1;
  // Planes per reference; 0 = the checkpoint's.
  int num_depths = 0;
  // Sources per reference: the first num_views of View::neighbors; 0 = the checkpoint's group size minus one
  // (2 for the shipped weights).
  int num_views = 0;
  // Memory for the network in GB (feature cache + cost volume + 3D U-Net); <= 0 = no limit.
  double memory_budget_gb = 4.0;
  // Bytes of the feature cache; -1 = an eighth of the budget (unlimited without a budget); 0 = no cache.
  int64_t feature_cache_bytes = -1;
  // Planes warped at a time; 0 = as many as the budget allows (all without a budget).
  int plane_chunk = 0;
  // The geometric filter of the second pass, against the reference's sources.
  ConsistencyOptions consistency;
  // The neighbours the geometric filter checks a reference against: the first filter_views of View::neighbors,
  // never fewer than its sources; 0 = its sources only; -1 = every neighbour (COLMAP checks against every source
  // image of patch-match.cfg). A surface that only two views see correctly, one of them not among the other's
  // network sources, is otherwise filtered out of both.
  int filter_views = 0;
  // Progress lines ("[i/N] ... elapsed, eta") to `log` (std::cout when null).
  bool verbose = true;
  std::ostream* log = nullptr;

  void Check() const;
};

using ImageLoader = std::function<RgbImage(int view)>;
// Raw depth of a view for the second pass; an empty map when the view has none (it is then not checked).
using DepthLoader = std::function<DepthMap(int view)>;

struct RawViewDepth {
  DepthMap depth;       // z-depth at the image's resolution
  DepthMap confidence;  // probability mass around the estimate, [0, 1]
  double seconds = 0.0;
};

struct GeometricViewDepth {
  DepthMap depth;             // raw depth, 0 where the pixel failed the cross-view check
  DepthMap occlusion;         // 1 where a pixel with depth failed the check, else 0
  DepthMap consistent_views;  // sources consistent with each pixel (a count)
  // Which sources those are (e.g. for COLMAP's consistency graph): the sources checked against, i.e. those of
  // SourcesOf(view) that have a raw depth, in that order, and for each a mask (1 = consistent) at the map's
  // size. consistent_views is the sum of the masks.
  std::vector<int> sources;
  std::vector<Mask> consistent_with;
};

struct SceneInferenceStats {
  int num_references = 0;
  int feature_computations = 0;  // images whose features were computed (more than the views when evicted)
  int feature_cache_hits = 0;
  int64_t feature_cache_peak_bytes = 0;
  int min_plane_chunk = 0;       // smallest number of planes warped at a time (D when never chunked)
  double raw_seconds = 0.0;
  double geometric_seconds = 0.0;
  double features_s = 0.0, warping_s = 0.0, regularization_s = 0.0, refinement_s = 0.0;
};

class SceneInference {
 public:
  explicit SceneInference(const SceneInferenceOptions& options);
  ~SceneInference();
  SceneInference(const SceneInference&) = delete;
  SceneInference& operator=(const SceneInference&) = delete;

  const NetworkOptions& network_options() const;

  // Pass 1: raw depth and confidence of each reference (indices into `views`, processed in this order; each
  // needs a depth range and at least one neighbour), handed to `sink` as soon as it is computed. Image k
  // must be a pinhole-family camera's size. Throws mvs2::Error naming the view otherwise.
  void PredictRaw(const ViewSet& views, const std::vector<int>& references, const ImageLoader& images,
                  const std::function<void(int view, RawViewDepth&& result)>& sink);

  // Pass 2: the geometric filter of each reference against the raw depths of FilterSourcesOf(view) (those
  // `raw_depths` has), one neighbour at a time (ConsistentWithNeighbour, network/geometric_filter.h: torch-free,
  // on num_threads; consistency.bilinear must be false), keeping at most one neighbourhood of maps (and at most
  // 32 maps) in memory. A
  // pixel passes with at least min(consistency.min_consistent_views, FilterSourcesOf(view).size()) consistent
  // neighbours: as COLMAP caps its filter_min_num_consistent, a reference with fewer neighbours than asked for is
  // judged by all it has; 0 keeps every pixel with depth (nothing filtered).
  void FilterGeometric(const ViewSet& views, const std::vector<int>& references, const DepthLoader& raw_depths,
                       const std::function<void(int view, GeometricViewDepth&& result)>& sink);

  // Planes warped at a time for a reference of this size with this many sources (D when no chunking).
  int PlaneChunkFor(int width, int height, int num_sources) const;
  // Estimated peak bytes of one reference (full-resolution stages, chunked warp, cost volume and 3D U-Net with
  // that chunk), excluding the feature cache.
  int64_t EstimateReferenceBytes(int width, int height, int num_sources, int plane_chunk) const;

  const SceneInferenceStats& stats() const;
  // The sources of a reference: its first num_views neighbours.
  std::vector<int> SourcesOf(const View& view) const;
  // The neighbours its geometric filter checks it against (filter_views): SourcesOf(view) and perhaps more.
  std::vector<int> FilterSourcesOf(const View& view) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace network
}  // namespace mvs2
