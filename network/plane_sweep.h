// Classic plane-sweep stereo, the no-learning baseline of issue 7: for a reference view and its sources, the
// same D fronto-parallel planes the network sweeps (between the reference's depth range), a photometric cost
// per plane (1 - ZNCC on a window, averaged over the sources that see the window), winner-take-all depth per
// pixel with a parabola fit between planes. Torch-free API in the style of network/depth_inference.h.
#pragma once

#include <vector>

#include "core/image.h"
#include "core/map.h"
#include "core/view.h"

namespace mvs2 {
namespace network {

struct PlaneSweepOptions {
  // Planes between the reference's depth_min and depth_max.
  int num_depths = 64;
  // Planes uniform in inverse depth instead of depth.
  bool inverse_depth = false;
  // Odd side of the ZNCC window.
  int window = 7;
  // Work at 1 / downscale of the image size (1 or 2; 2 is 4x cheaper). The maps come out at that size.
  int downscale = 1;
  // Sub-plane refinement: a parabola through the best plane's cost and its two neighbours.
  bool subpixel = true;
  // A pixel needs at least this many sources seeing its whole window at the winning plane; else depth 0.
  int min_sources = 1;
  // Pixels whose winning cost (mean 1 - ZNCC, in [0, 2]) is above this get depth 0; >= 2 keeps every pixel.
  double max_cost = 2.0;
  // Planes warped at once (memory: about 12 floats per pixel, plane and source).
  int planes_per_chunk = 16;
  // LibTorch intra-op threads; -1 = all cores, 0 = leave as is.
  int num_threads = -1;

  // Throws mvs2::Error naming the first bad field and its value.
  void Check() const;
};

// Maps follow core's dense-map pixel convention (core/depth_geometry.h), as depth_inference.h's do.
struct PlaneSweepDepth {
  DepthMap depth;    // z-depth at the working resolution, 0 where no estimate
  DepthMap cost;     // winning mean 1 - ZNCC (2 where no source saw the pixel)
  DepthMap sources;  // sources that saw the window at the winning plane (a count, stored as float)
};

// Depth of views[reference] from the sources views[sources[k]]. Every view needs a pinhole camera of its
// image's size; the reference needs a depth range. Throws mvs2::Error naming the view otherwise.
PlaneSweepDepth PlaneSweepReference(const std::vector<View>& views, const std::vector<RgbImage>& images,
                                    int reference, const std::vector<int>& sources,
                                    const PlaneSweepOptions& options);

// Every view of the group the reference once, all other views its sources.
std::vector<PlaneSweepDepth> PlaneSweepGroup(const std::vector<View>& views, const std::vector<RgbImage>& images,
                                             const PlaneSweepOptions& options);

}  // namespace network
}  // namespace mvs2
