// `mvs2 sfm` (photos to a COLMAP dense workspace through the colmap binary) and `mvs2 view_selection`
// (stereo/patch-match.cfg from the sparse points).
#include <iostream>
#include <memory>
#include <string>

#include <boost/program_options.hpp>

#include "colmap_plugin/colmap_runner.h"
#include "colmap_plugin/view_selection.h"
#include "core/error.h"
#include "core/file_io.h"
#include "pipelines/commands/command.h"

namespace po = boost::program_options;

namespace mvs2 {
namespace cli {
namespace {

int RunSfmCommand(int argc, char** argv) {
  std::string image_path, workspace_path;
  colmap::SfmOptions sfm;
  po::options_description options("Options (defaults suit small photo sets; see colmap_plugin/colmap_runner.h)");
  options.add_options()
      ("image_path", po::value<std::string>(&image_path)->required(), "folder of input photos")
      ("workspace_path", po::value<std::string>(&workspace_path)->required(),
       "output: the dense workspace (images/, sparse/, stereo/) and sfm/ (database, models, logs)")
      ("colmap_path", po::value<std::string>(&sfm.colmap_binary)->default_value(sfm.colmap_binary),
       "the colmap executable")
      ("SfM.camera_model", po::value<std::string>(&sfm.camera_model)->default_value(sfm.camera_model),
       "COLMAP camera model of the photos")
      ("SfM.single_camera", po::value<bool>(&sfm.single_camera)->default_value(sfm.single_camera),
       "one camera shared by all photos")
      ("SfM.matcher", po::value<std::string>(&sfm.matcher)->default_value(sfm.matcher),
       "auto, exhaustive, sequential, vocab_tree or spatial (auto: exhaustive up to SfM.exhaustive_max_images "
       "photos; above, spatial when every photo has GPS, else sequential when the names are one numbered sequence "
       "and a probe of a few pairs finds consecutive photos matching and far ones not, else vocab_tree)")
      ("SfM.exhaustive_max_images", po::value<int>(&sfm.exhaustive_max_images)->default_value(
           sfm.exhaustive_max_images), "auto matcher: exhaustive up to this many photos")
      ("SfM.sequential_overlap", po::value<int>(&sfm.sequential_overlap)->default_value(sfm.sequential_overlap),
       "sequential matcher: successors matched per photo")
      ("SfM.vocab_tree_num_images", po::value<int>(&sfm.vocab_tree_num_images)->default_value(
           sfm.vocab_tree_num_images), "vocab_tree matcher: most similar photos matched per photo")
      ("SfM.vocab_tree_path", po::value<std::string>(&sfm.vocab_tree_path),
       "vocab_tree matcher: a colmap vocabulary tree file (default: built from the photos' own features and kept "
       "in WORKSPACE/.mvs2/vocab_tree)")
      ("SfM.spatial_max_num_neighbors", po::value<int>(&sfm.spatial_max_num_neighbors)->default_value(
           sfm.spatial_max_num_neighbors), "spatial matcher: nearest photos by GPS matched per photo")
      ("SfM.spatial_max_distance", po::value<double>(&sfm.spatial_max_distance)->default_value(
           sfm.spatial_max_distance), "spatial matcher: farthest neighbour, metres")
      ("SfM.refine_principal_point", po::value<bool>(&sfm.refine_principal_point)->default_value(
           sfm.refine_principal_point), "bundle adjustment refines the shared camera's principal point")
      ("SfM.max_num_features", po::value<int>(&sfm.max_num_features)->default_value(sfm.max_num_features),
       "SIFT features per photo")
      ("SfM.max_image_size", po::value<int>(&sfm.max_image_size)->default_value(sfm.max_image_size),
       "longest side of the undistorted images, -1 = keep")
      ("SfM.num_threads", po::value<int>(&sfm.num_threads)->default_value(sfm.num_threads), "-1 = all cores");
  po::variables_map vm;
  if (!ParseCommandLine(argc, argv, "Usage: mvs2 sfm --image_path DIR --workspace_path DIR [options]", options, vm)) {
    return 0;
  }
  // The workspace's lock, as mvs2-pipeline takes it: neither may write a workspace the other is writing.
  const std::unique_ptr<FileLock> lock = LockWorkspace(workspace_path);
  const colmap::SfmResult result = colmap::RunSfm(image_path, workspace_path, sfm);
  std::cout << colmap::FormatSfmResult(result);
  return 0;
}

int RunViewSelectionCommand(int argc, char** argv) {
  std::string workspace_path;
  bool overwrite = false;
  colmap::ViewSelectionOptions vs;
  po::options_description options("Options");
  options.add_options()
      ("workspace_path", po::value<std::string>(&workspace_path)->required(), "a COLMAP dense workspace")
      ("overwrite", po::value<bool>(&overwrite)->default_value(false),
       "replace a user-supplied stereo/patch-match.cfg instead of reading it")
      ("ViewSelection.num_neighbors", po::value<int>(&vs.num_neighbors)->default_value(vs.num_neighbors),
       "source views per reference view")
      ("ViewSelection.min_score", po::value<double>(&vs.min_score)->default_value(vs.min_score),
       "minimum pair score (sum over shared points of the angle prior)")
      ("ViewSelection.angle_prior_deg", po::value<double>(&vs.angle_prior_deg)->default_value(vs.angle_prior_deg),
       "ideal triangulation angle")
      ("ViewSelection.sigma_below_deg", po::value<double>(&vs.sigma_below_deg)->default_value(vs.sigma_below_deg),
       "width of the prior below the ideal angle")
      ("ViewSelection.sigma_above_deg", po::value<double>(&vs.sigma_above_deg)->default_value(vs.sigma_above_deg),
       "width of the prior above the ideal angle");
  po::variables_map vm;
  if (!ParseCommandLine(argc, argv, "Usage: mvs2 view_selection --workspace_path DIR [options]", options, vm)) return 0;
  const colmap::WorkspaceViewSelection selection = colmap::SelectWorkspaceViews(workspace_path, vs, overwrite);
  size_t with_neighbors = 0;
  for (const auto& list : selection.neighbors) with_neighbors += list.empty() ? 0 : 1;
  std::cout << (selection.from_user_config ? "read the user's " : "wrote ") << selection.config_path << ": "
            << with_neighbors << " of " << selection.neighbors.size() << " images have source views" << std::endl;
  for (const std::string& name : selection.skipped) {
    std::cout << "warning: image '" << name << "' has no neighbour with score >= " << vs.min_score
              << "; left out of patch-match.cfg" << std::endl;
  }
  return 0;
}

}  // namespace

MVS2_COMMAND("sfm", "structure-from-motion with the colmap binary: photos to a dense workspace", RunSfmCommand);
MVS2_COMMAND("view_selection", "write (or read a user's) stereo/patch-match.cfg from the sparse points",
             RunViewSelectionCommand);

}  // namespace cli
}  // namespace mvs2
