// mvs2 stereo_fusion: COLMAP's flags where they mean the same, plus the fusion's own.
#include <iostream>
#include <string>
#include <tuple>

#include <boost/program_options.hpp>

#include "core/progress.h"
#include "pipelines/commands/command.h"
#include "pipelines/stereo_fusion/stereo_fusion.h"

namespace po = boost::program_options;

namespace mvs2 {
namespace cli {
namespace {

int RunStereoFusionCommand(int argc, char** argv) {
  StereoFusionOptions options;
  std::string workspace_format = "COLMAP", output_type = "PLY", tile;
  fusion::FusionOptions& f = options.fusion;
  fusion::PointFilterOptions& filters = options.filters;
  po::options_description desc("mvs2 stereo_fusion: fuse a COLMAP dense workspace's depth maps into fused.ply");
  // clang-format off
  desc.add_options()
    ("workspace_path", po::value(&options.workspace_path)->required(), "COLMAP dense workspace")
    ("workspace_format", po::value(&workspace_format)->default_value(workspace_format), "COLMAP (only)")
    ("input_type", po::value(&options.input_type)->default_value(options.input_type), "geometric | photometric")
    ("output_type", po::value(&output_type)->default_value(output_type), "PLY (only)")
    ("output_path", po::value(&options.output_path), "fused.ply to write (default WORKSPACE/fused.ply)")
    ("bbox_path", po::value(&options.bbox_path), "file with min_x min_y min_z max_x max_y max_z")
    ("StereoFusion.mask_path", po::value(&options.mask_path), "masks MASK_PATH/NAME.png, zero = excluded")
    ("StereoFusion.num_threads", po::value(&f.num_threads)->default_value(f.num_threads), "-1 = all cores")
    ("StereoFusion.min_num_pixels", po::value(&f.min_num_pixels)->default_value(f.min_num_pixels),
     "views that must agree, the reference included")
    ("StereoFusion.adaptive_min_num_pixels", po::value(&f.adaptive_min_num_pixels)->default_value(f.adaptive_min_num_pixels),
     "where fewer views can see a point, as many as can (at least 2) must agree (1/0)")
    ("StereoFusion.max_reproj_error", po::value(&f.max_reproj_error)->default_value(f.max_reproj_error), "pixels")
    ("StereoFusion.max_depth_error", po::value(&f.max_depth_error)->default_value(f.max_depth_error), "relative")
    ("StereoFusion.max_normal_error", po::value(&f.max_normal_error)->default_value(f.max_normal_error), "degrees")
    ("StereoFusion.check_num_images", po::value(&options.check_num_images)->default_value(options.check_num_images),
     "neighbours checked per image (those sharing the most sparse points)")
    ("StereoFusion.skip_clipped_margin", po::value(&f.skip_clipped_margin)->default_value(f.skip_clipped_margin),
     "skip pixels whose 5x5 image patch is within this many grey levels of black or white ... (0 = off)")
    ("StereoFusion.skip_flat_std", po::value(&f.skip_flat_std)->default_value(f.skip_flat_std),
     "... and flat: standard deviation at most this many grey levels (0 = off)")
    ("StereoFusion.min_confidence", po::value(&f.min_confidence)->default_value(f.min_confidence),
     "skip pixels below this network confidence (stereo/confidence_maps); 0 = off")
    ("StereoFusion.two_view_min_confidence",
     po::value(&f.two_view_min_confidence)->default_value(f.two_view_min_confidence),
     "where fewer views agree than min_num_pixels asks for, two suffice when both pixels have at least this "
     "network confidence (stereo/confidence_maps; none there: no pixel is); 0 = off")
    ("StereoFusion.use_occlusion_maps", po::value(&options.use_occlusion_maps)->default_value(true),
     "skip pixels marked occluded in stereo/occlusion_maps when present")
    ("StereoFusion.sor_neighbors", po::value(&filters.sor_neighbors)->default_value(filters.sor_neighbors),
     "statistical outlier removal: neighbours (0 = off)")
    ("StereoFusion.sor_std_ratio", po::value(&filters.sor_std_ratio)->default_value(filters.sor_std_ratio),
     "statistical outlier removal: standard deviations")
    ("StereoFusion.voxel_size", po::value(&filters.voxel_size)->default_value(filters.voxel_size),
     "voxel-grid down-sampling edge, scene units (0 = off)")
    ("tile", po::value(&tile),
     "I/N: only tile I of N of the scene's box (WORKSPACE/fusion_tiles/tile-I-of-N.ply; mvs2 merge_fusion joins them)")
    ("tile_overlap", po::value(&options.tile_overlap)->default_value(options.tile_overlap, "automatic"),
     "scene units a tile's region reaches past its core (< 0 = automatic)");
  // clang-format on
  po::variables_map vm;
  if (!ParseCommandLine(argc, argv, "Usage: mvs2 stereo_fusion --workspace_path DIR [options]", desc, vm)) return 0;
  if (!tile.empty()) std::tie(options.tile_index, options.num_tiles) = ParseTile(tile);
  MVS2_CHECK(workspace_format == "COLMAP", "stereo_fusion: only --workspace_format COLMAP is supported, got "
                                               << workspace_format);
  MVS2_CHECK(output_type == "PLY", "stereo_fusion: only --output_type PLY is supported, got " << output_type);

  const StereoFusionSummary summary = RunStereoFusion(options);
  std::cout << "stereo_fusion: " << summary.num_points << " points from " << summary.num_images << " images ("
            << summary.skipped.size() << " skipped, " << summary.stats.num_fused_pixels << " of "
            << summary.stats.num_valid_pixels << " valid pixels fused";
  if (summary.stats.num_two_view_points > 0) {
    std::cout << ", " << summary.stats.num_two_view_points << " points from two confident views";
  }
  if (summary.num_points != summary.num_points_before_filters) {
    std::cout << ", " << summary.num_points_before_filters << " before filtering";
  }
  if (options.num_tiles > 0) {
    std::cout << "; tile " << options.tile_index << "/" << options.num_tiles << ": "
              << summary.stats.num_views_outside_tile << " views outside it, " << summary.stats.num_overlap_points
              << " points of the overlap left to their tiles";
  }
  std::cout << ") in " << Progress::FormatDuration(summary.stats.seconds) << " (loading "
            << Progress::FormatDuration(summary.stats.load_seconds) << ", checks "
            << Progress::FormatDuration(summary.stats.check_seconds) << ", commits "
            << Progress::FormatDuration(summary.stats.commit_seconds) << ") -> " << summary.output_path << std::endl;
  return 0;
}

int RunMergeFusionCommand(int argc, char** argv) {
  MergeFusionOptions options;
  fusion::PointFilterOptions& filters = options.filters;
  po::options_description desc(
      "mvs2 merge_fusion: join the tiles of mvs2 stereo_fusion --tile I/N into one fused.ply + fused.ply.vis");
  // clang-format off
  desc.add_options()
    ("workspace_path", po::value(&options.workspace_path)->required(), "COLMAP dense workspace")
    ("input_path", po::value(&options.input_path), "folder of tile-I-of-N.ply (default WORKSPACE/fusion_tiles)")
    ("output_path", po::value(&options.output_path), "fused.ply to write (default WORKSPACE/fused.ply)")
    ("num_tiles", po::value(&options.num_tiles)->default_value(0), "N (0 = the N of the tiles found)")
    ("StereoFusion.sor_neighbors", po::value(&filters.sor_neighbors)->default_value(filters.sor_neighbors),
     "statistical outlier removal over the merged cloud: neighbours (0 = off)")
    ("StereoFusion.sor_std_ratio", po::value(&filters.sor_std_ratio)->default_value(filters.sor_std_ratio),
     "statistical outlier removal: standard deviations")
    ("StereoFusion.voxel_size", po::value(&filters.voxel_size)->default_value(filters.voxel_size),
     "voxel-grid down-sampling edge over the merged cloud, scene units (0 = off)");
  // clang-format on
  po::variables_map vm;
  if (!ParseCommandLine(argc, argv, "Usage: mvs2 merge_fusion --workspace_path DIR [options]", desc, vm)) return 0;
  const MergeFusionSummary summary = RunMergeFusion(options);
  std::cout << "merge_fusion: " << summary.num_points << " points from " << summary.num_tiles << " tiles";
  if (summary.num_points != summary.num_points_before_filters) {
    std::cout << " (" << summary.num_points_before_filters << " before filtering)";
  }
  std::cout << " in " << Progress::FormatDuration(summary.seconds) << " -> " << summary.output_path << std::endl;
  return 0;
}

}  // namespace

MVS2_COMMAND("merge_fusion", "join the tiles of stereo_fusion --tile I/N into one fused.ply + .vis",
             RunMergeFusionCommand);

MVS2_COMMAND("stereo_fusion", "fuse depth maps into fused.ply + fused.ply.vis (COLMAP's stereo_fusion)",
             RunStereoFusionCommand);

}  // namespace cli
}  // namespace mvs2
