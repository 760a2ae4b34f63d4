// The network's public, torch-free API: depth, confidence and the geometric (cross-view) filter for a group of
// views, from core types. This is what pipelines/ calls; LibTorch stays inside network/*.cc.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "core/image.h"
#include "core/map.h"
#include "core/view.h"
#include "network/network_options.h"

namespace mvs2 {
namespace network {

struct DepthInferenceOptions {
  // Checkpoint to load (network/checkpoint.h); required. Its NetworkOptions decide the architecture.
  std::string checkpoint_path;
  // "cpu", "cuda" or "cuda:K"; CUDA without a usable device is an error, never a silent fallback.
  std::string device = "cpu";
  // LibTorch intra-op threads; -1 = all cores.
  int num_threads = -1;
  // Planes per reference; 0 keeps the checkpoint's num_depths (the network works in plane coordinates, so a
  // different count at test time is valid, trading time for depth resolution).
  int num_depths = 0;
  // The geometric filter between the views of the group.
  ConsistencyOptions consistency;
  // Zero the depth of pixels that fail the geometric filter (they stay in `consistent_views` as 0 or less).
  bool filter_depth = true;

  void Check() const;
};

// Maps follow core's dense-map pixel convention (core/depth_geometry.h, kMapPixelOffset), as COLMAP's do.
struct ViewDepth {
  DepthMap depth;             // z-depth at the image's resolution, 0 where filtered out
  DepthMap confidence;        // probability mass around the estimate, [0, 1]
  DepthMap consistent_views;  // neighbours in the group consistent with each pixel (a count, stored as float)
  Mask valid;                 // 255 where the pixel passed the geometric filter, else 0
};

class DepthInference {
 public:
  explicit DepthInference(const DepthInferenceOptions& options);
  ~DepthInference();
  DepthInference(const DepthInference&) = delete;
  DepthInference& operator=(const DepthInference&) = delete;

  const NetworkOptions& network_options() const;

  // One depth map per view of the group, each view the reference once. views[k] must have a pinhole camera of
  // images[k]'s size and a depth range; all images of a group must have the same size (any size: it is padded
  // to the network's stride internally). Throws mvs2::Error naming the view otherwise.
  std::vector<ViewDepth> Run(const std::vector<View>& views, const std::vector<RgbImage>& images);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace network
}  // namespace mvs2
