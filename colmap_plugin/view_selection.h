// View selection: each image's best source views, scored from the sparse points they share with the
// triangulation angle at each point (MVSNet's score), and their exchange with COLMAP's stereo/patch-match.cfg.
#pragma once

#include <string>
#include <vector>

#include "colmap_plugin/dense_io.h"
#include "colmap_plugin/depth_range.h"
#include "colmap_plugin/sparse_model.h"

namespace mvs2 {
namespace colmap {

struct ViewSelectionOptions {
  // At most this many neighbours per view, best first.
  int num_neighbors = 10;
  // A pair scores sum over shared points of G(angle); pairs below min_score are not neighbours. One point at
  // the ideal angle scores 1. On templeSparseRing (16 views, 22 degrees apart) each view's two ring neighbours
  // score 1.8-146 and the next best 0.06 or less: 1 keeps the useful pairs and drops the very oblique ones,
  // which would only add wrong matches to the cost volume.
  double min_score = 1.0;
  // G(angle) = exp(-(angle - prior)^2 / (2 sigma^2)), sigma = sigma_below under the prior and sigma_above over
  // it (MVSNet: 5, 1 and 10 degrees): a very small baseline gives poor depth, a large one poor matching.
  double angle_prior_deg = 5.0;
  double sigma_below_deg = 1.0;
  double sigma_above_deg = 10.0;

  // Throws naming the bad field and its value.
  void Check() const;
};

// G(angle) above for a triangulation angle in degrees.
double TriangulationAngleScore(double angle_deg, const ViewSelectionOptions& options);

struct ViewNeighbor {
  int image = -1;            // index into the model's images (file order)
  double score = 0.0;
  int num_shared_points = 0;
};

// For each image (file order), every other image sharing points with it, by decreasing score.
std::vector<std::vector<ViewNeighbor>> ScoreViewPairs(const Reconstruction& model, const ViewSelectionOptions& options);

// The selected neighbours of each image: top num_neighbors with score >= min_score, best first.
std::vector<std::vector<ViewNeighbor>> SelectViews(const Reconstruction& model, const ViewSelectionOptions& options);

// patch-match.cfg entries (source lists) for the images that have neighbours; images without any are left out
// (they cannot be reference views) and each is reported in `skipped` when not null.
std::vector<PatchMatchEntry> ToPatchMatchEntries(const Reconstruction& model,
                                                 const std::vector<std::vector<ViewNeighbor>>& neighbors,
                                                 std::vector<std::string>* skipped = nullptr);

// Neighbour indices per image from a user's patch-match.cfg (read from `source`, for messages): explicit lists
// are taken as they are, "__auto__, N" takes our top N by score (no min_score), "__all__" every other image.
// Images the file does not mention get no neighbours. An unknown image name, a reference listed twice, or an
// image listed as its own source throws naming the file and the name.
std::vector<std::vector<int>> NeighborsFromPatchMatchConfig(const Reconstruction& model,
                                                            const std::vector<PatchMatchEntry>& entries,
                                                            const ViewSelectionOptions& options,
                                                            const std::string& source);

// Neighbour indices (best first) of each selection.
std::vector<std::vector<int>> NeighborIndices(const std::vector<std::vector<ViewNeighbor>>& neighbors);

// The views of the model (file order) with their depth ranges (ComputeDepthRanges, fallbacks logged to `log`)
// and the given neighbours (one list per image, e.g. NeighborIndices(SelectViews(...)) or
// WorkspaceViewSelection::neighbors): what the network and fusion consume. Passes ViewSet::Check().
ViewSet MakeViewSet(const Reconstruction& model, const std::vector<std::vector<int>>& neighbors,
                    const DepthRangeOptions& depth_options, std::ostream* log = nullptr);

// The view selection of a dense workspace (WORKSPACE/sparse, WORKSPACE/stereo/patch-match.cfg).
struct WorkspaceViewSelection {
  std::vector<std::vector<int>> neighbors;  // per image of WORKSPACE/sparse, file order, best first
  bool from_user_config = false;            // true: read from a patch-match.cfg the user supplied
  std::string config_path;
  std::vector<std::string> skipped;         // images left out of a written config (no neighbour passed)
};

// A patch-match.cfg whose entries are all "__auto__, N" is what colmap image_undistorter writes by default: it
// is replaced by our selection (SelectViews, written in COLMAP's syntax). Any other existing file was supplied
// by the user and is read (NeighborsFromPatchMatchConfig), unless `overwrite` is set.
WorkspaceViewSelection SelectWorkspaceViews(const std::string& workspace_path, const ViewSelectionOptions& options,
                                            bool overwrite = false);
// The same with WORKSPACE/sparse already read into `model`, so that a caller that holds it does not hold it twice.
WorkspaceViewSelection SelectWorkspaceViews(const Reconstruction& model, const std::string& workspace_path,
                                            const ViewSelectionOptions& options, bool overwrite = false);

}  // namespace colmap
}  // namespace mvs2
