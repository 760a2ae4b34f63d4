// mvs2 patch_match_stereo: COLMAP's flags where they mean the same, plus the network's own.
#include <iostream>

#include <boost/program_options.hpp>

#include "core/progress.h"
#include "pipelines/commands/command.h"
#include "pipelines/commands/network_commands.h"
#include "pipelines/patch_match_stereo/patch_match_stereo.h"

namespace po = boost::program_options;

namespace mvs2 {
namespace cli {
namespace {

int RunPatchMatchStereoCommand(int argc, char** argv) {
  PatchMatchStereoOptions options;
  po::options_description desc(
      "mvs2 patch_match_stereo: the MVS2 network's depth, normal, confidence and occlusion maps for a COLMAP "
      "dense workspace, where colmap patch_match_stereo writes its own");
  // clang-format off
  desc.add_options()
    ("workspace_path", po::value(&options.workspace_path)->required(), "COLMAP dense workspace (image_undistorter)")
    ("workspace_format", po::value(&options.workspace_format)->default_value(options.workspace_format), "COLMAP (only)")
    ("PatchMatchStereo.max_image_size", po::value(&options.max_image_size)->default_value(options.max_image_size),
     "largest image side the network sees (images downscaled as COLMAP does); -1 = as they are")
    ("PatchMatchStereo.geom_consistency", po::value(&options.geom_consistency)->default_value(true),
     "also write the geometric maps (cross-view consistency)")
    ("num_depths", po::value(&options.num_depths)->default_value(options.num_depths), "depth planes; 0 = the checkpoint's")
    ("num_views", po::value(&options.num_views)->default_value(options.num_views), "source views per reference; 0 = the checkpoint's group size minus one")
    ("weights", po::value(&options.weights), "network checkpoint (default: network/default_weights.h)")
    ("device", po::value(&options.device)->default_value(options.device), "cpu | cuda | cuda:K")
    ("num_threads", po::value(&options.num_threads)->default_value(options.num_threads), "-1 = all cores")
    ("memory_budget_gb", po::value(&options.memory_budget_gb)->default_value(options.memory_budget_gb),
     "memory for the network (feature cache, chunked cost volumes); <= 0 = no limit")
    ("adapt_iters", po::value(&options.adapt_iters)->default_value(options.adapt_iters),
     "self-supervised fine-tuning steps on the scene first (0 = none)")
    ("overwrite", po::bool_switch(&options.overwrite), "recompute maps that already exist");
  // clang-format on
  po::variables_map vm;
  if (!ParseCommandLine(argc, argv, "Usage: mvs2 patch_match_stereo --workspace_path DIR [options]", desc, vm)) {
    return 0;
  }
  const PatchMatchStereoSummary summary = RunPatchMatchStereo(options);
  std::cout << "patch_match_stereo: " << summary.num_images << " images (" << summary.num_resumed << " resumed, "
            << summary.skipped.size() << " skipped) in " << Progress::FormatDuration(summary.seconds)
            << ", peak memory " << summary.peak_memory_gb << " GB -> " << options.workspace_path << "/stereo"
            << std::endl;
  return 0;
}

}  // namespace

MVS2_COMMAND(kPatchMatchStereoCommand.name, kPatchMatchStereoCommand.summary, RunPatchMatchStereoCommand);

}  // namespace cli
}  // namespace mvs2
