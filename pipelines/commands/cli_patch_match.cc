// mvs2 patch_match_stereo: every option of COLMAP 3.8's `colmap patch_match_stereo` (src/exe/mvs.cc: the
// command's own and OptionManager's PatchMatchStereo group, src/util/option_manager.cc: --project_path,
// --log_to_stderr, --log_level, --random_seed), so COLMAP's scripts run with one word changed, plus the
// network's own options. This file only parses: which COLMAP options were given goes into
// ColmapPatchMatchOptions, and patch_match_stereo.h decides what they do (docs/PATCH_MATCH_STEREO.md).
//
// Versions differ: COLMAP 3.8 is the reference. Later versions renamed random_seed to default_random_seed and
// replaced log_to_stderr by log_target; 3.8 also rejects a --project_path file with keys of other commands
// (COLMAP 3.13 warns instead, as we do) and, given --project_path, ignores the rest of the command line (we let
// the command line win over the file, as a reader of the script would expect).
#include <fstream>
#include <iostream>
#include <optional>
#include <string>
#include <vector>

#include <boost/program_options.hpp>

#include "core/error.h"
#include "core/progress.h"
#include "pipelines/commands/command.h"
#include "pipelines/commands/network_commands.h"
#include "pipelines/patch_match_stereo/patch_match_stereo.h"

namespace po = boost::program_options;

namespace mvs2 {
namespace cli {
namespace {

// COLMAP's PatchMatchStereo options that only its patch-match algorithm has (src/mvs/patch_match.h, 3.8
// defaults): typed as COLMAP types them, so a value COLMAP would not parse fails here too.
struct IgnoredOption {
  const char* name;
  bool integer;
  const char* colmap_default;
  const char* what;
};
constexpr IgnoredOption kIgnoredOptions[] = {
    {"window_radius", true, "5", "half window of the NCC cost"},
    {"window_step", true, "1", "pixels skipped in the NCC window"},
    {"sigma_spatial", false, "-1", "spatial sigma of the bilateral NCC"},
    {"sigma_color", false, "0.2", "colour sigma of the bilateral NCC"},
    {"num_samples", true, "15", "Monte Carlo samples of the source selection"},
    {"ncc_sigma", false, "0.6", "spread of the NCC likelihood"},
    {"min_triangulation_angle", false, "1", "degrees; sources of \"__auto__, N\" (ours are scored by angle)"},
    {"incident_angle_sigma", false, "0.9", "spread of the incident angle likelihood"},
    {"num_iterations", true, "5", "patch-match sweeps"},
    {"geom_consistency_regularizer", false, "0.3", "weight of the geometric term in the matching cost"},
    {"geom_consistency_max_cost", false, "3", "cap of the geometric term in the matching cost"},
    {"filter_min_ncc", false, "0.1", "photometric filter on NCC (the network has no NCC)"},
};

bool Given(const po::variables_map& vm, const std::string& name) {
  return vm.count(name) > 0 && !vm[name].defaulted();
}

template <typename T>
std::optional<T> IfGiven(const po::variables_map& vm, const std::string& name) {
  if (!Given(vm, name)) return std::nullopt;
  return vm[name].as<T>();
}

// COLMAP's project file (as its GUI or `colmap project_generator` writes it: key=value lines, [Section]
// headers) into `vm`, under what the command line already set. Keys of other COLMAP commands are skipped with
// one line; an unknown PatchMatchStereo key is an error, as on the command line.
void StoreProjectFile(const std::string& path, const po::options_description& desc, po::variables_map& vm) {
  std::ifstream file(path);
  MVS2_CHECK(file.is_open(), path << ": the --project_path file cannot be read");
  const po::parsed_options parsed = po::parse_config_file(file, desc, /*allow_unregistered=*/true);
  int others = 0;
  for (const po::option& option : parsed.options) {
    if (!option.unregistered) continue;
    if (option.string_key.rfind("PatchMatchStereo.", 0) == 0) throw po::unknown_option(option.string_key);
    ++others;
  }
  po::store(parsed, vm);
  if (others > 0) {
    std::cout << "patch_match_stereo: " << path << ": " << others
              << " options of other COLMAP commands ignored (database_path, [ImageReader], [StereoFusion], ...)"
              << std::endl;
  }
}

int RunPatchMatchStereoCommand(int argc, char** argv) {
  PatchMatchStereoOptions options;
  ColmapPatchMatchOptions& colmap = options.colmap;

  po::options_description honoured("COLMAP 3.8 options, honoured (docs/PATCH_MATCH_STEREO.md)");
  // clang-format off
  honoured.add_options()
    ("workspace_path", po::value(&options.workspace_path)->required(), "COLMAP dense workspace (image_undistorter)")
    ("workspace_format", po::value(&options.workspace_format)->default_value(options.workspace_format),
     "COLMAP (PMVS is an error)")
    ("pmvs_option_name", po::value<std::string>()->default_value("option-all"), "PMVS only: a warning when given")
    ("config_path", po::value<std::string>(),
     "patch-match.cfg to read instead of WORKSPACE/stereo/patch-match.cfg (never written)")
    ("project_path", po::value<std::string>(),
     "COLMAP project .ini (key=value, [PatchMatchStereo] section) for any option here; the command line wins, "
     "other commands' keys are skipped")
    ("random_seed", po::value<int>()->default_value(0), "seed of --adapt_iters' adaptation (nothing else is random)")
    ("PatchMatchStereo.max_image_size", po::value(&options.max_image_size)->default_value(options.max_image_size),
     "largest image side the network sees (images downscaled as COLMAP does); -1 = as they are")
    ("PatchMatchStereo.gpu_index", po::value<std::string>()->default_value("-1"),
     "-1 = --device; K = --device cuda:K; a list K,L uses its first")
    ("PatchMatchStereo.depth_min", po::value<double>()->default_value(-1.0, "-1"),
     "with depth_max, every view's depth range; -1 = from the sparse points")
    ("PatchMatchStereo.depth_max", po::value<double>()->default_value(-1.0, "-1"), "see depth_min")
    ("PatchMatchStereo.geom_consistency", po::value(&options.geom_consistency)->default_value(true),
     "also write the geometric maps (cross-view consistency)")
    ("PatchMatchStereo.filter", po::value<bool>()->default_value(true),
     "filter the geometric maps (false: they are the photometric depth)")
    ("PatchMatchStereo.filter_min_triangulation_angle", po::value<double>()->default_value(3.0, "3"),
     "degrees; a source agrees only where its ray meets the reference's at least at this angle")
    ("PatchMatchStereo.filter_min_num_consistent", po::value<int>()->default_value(2),
     "sources that must agree with a pixel (capped by the reference's sources)")
    ("PatchMatchStereo.filter_geom_consistency_max_cost", po::value<double>()->default_value(1.0, "1"),
     "largest forward-backward reprojection error, pixels")
    ("PatchMatchStereo.cache_size", po::value<double>()->default_value(32.0, "32"),
     "GB: the network's memory budget (--memory_budget_gb wins when given too)")
    ("PatchMatchStereo.allow_missing_files", po::value<bool>()->default_value(false),
     "skip images whose file is missing (and leave images without a mask unmasked)")
    ("PatchMatchStereo.write_consistency_graph", po::value<bool>()->default_value(false),
     "also write stereo/consistency_graphs/NAME.geometric.bin (COLMAP's format)");
  // clang-format on

  po::options_description ignored(
      "COLMAP 3.8 options, accepted but ignored: COLMAP's patch-match parameters (one warning each when given) "
      "and logging (no effect)");
  for (const IgnoredOption& option : kIgnoredOptions) {
    const std::string name = std::string("PatchMatchStereo.") + option.name;
    const std::string what = std::string(option.what) + " (COLMAP's default " + option.colmap_default + ")";
    if (option.integer) {
      ignored.add_options()(name.c_str(), po::value<int>(), what.c_str());
    } else {
      ignored.add_options()(name.c_str(), po::value<double>(), what.c_str());
    }
  }
  // clang-format off
  ignored.add_options()
    ("log_to_stderr", po::value<bool>()->default_value(false), "no effect: progress goes to stdout")
    ("log_level", po::value<int>()->default_value(2), "no effect");

  po::options_description own("MVS2's own options");
  own.add_options()
    ("num_depths", po::value(&options.num_depths)->default_value(options.num_depths), "depth planes; 0 = the checkpoint's")
    ("num_views", po::value(&options.num_views)->default_value(options.num_views), "source views per reference; 0 = the checkpoint's group size minus one")
    ("filter_views", po::value(&options.filter_views)->default_value(options.filter_views),
     "neighbours the geometric filter checks each reference against (never fewer than its sources); 0 = its sources, -1 = all")
    ("weights", po::value(&options.weights), "network checkpoint (default: network/default_weights.h)")
    ("device", po::value(&options.device)->default_value(options.device), "cpu | cuda | cuda:K")
    ("num_threads", po::value(&options.num_threads)->default_value(options.num_threads), "-1 = all cores")
    ("memory_budget_gb", po::value<double>(),
     "memory for the network (feature cache, chunked cost volumes); <= 0 = no limit; default 4, or "
     "--PatchMatchStereo.cache_size when given")
    ("adapt_iters", po::value(&options.adapt_iters)->default_value(options.adapt_iters),
     "self-supervised fine-tuning steps on the scene first (0 = none)")
    ("refine_views", po::value(&options.refine_views)->default_value(options.refine_views),
     "photometric refinement of the depth at full resolution against this many neighbours (0 = off)")
    ("refine_wide", po::value(&options.refine_wide)->default_value(options.refine_wide),
     "the refinement's wide search where the photos do not confirm the network's depth: depths swept (0 = off)")
    ("refine_propagation", po::value(&options.refine_propagation)->default_value(options.refine_propagation),
     "the refinement's patch-match propagation: sweeps in which each pixel tries its neighbours' planes (0 = off)")
    ("refine_fallback_views", po::value(&options.refine_fallback_views)->default_value(options.refine_fallback_views),
     "then refine the pixels the first refine_views neighbours leave unconfirmed against this many more (0 = off)")
    ("refine_polish", po::value(&options.refine_polish)->default_value(options.refine_polish),
     "after the propagation, a last local search around every plane it moved a pixel to (0 | 1)")
    ("refine_bilateral", po::value(&options.refine_bilateral)->default_value(options.refine_bilateral),
     "the refinement's bilateral NCC: sigma of its grey weight, 8-bit levels (0 = plain NCC)")
    ("refine_perturb", po::value(&options.refine_perturb)->default_value(options.refine_perturb),
     "the propagation's random refinement (perturbed normals and depths) of the planes scoring under this NCC (0 = off)")
    ("mask_path", po::value(&options.mask_path),
     "masks MASK_PATH/NAME.png of the workspace images (zero = no depth), as --StereoFusion.mask_path")
    ("image_list", po::value(&options.image_list),
     "a chunk: compute only the references named in this file (one per line); chunks may run at once")
    ("image_range", po::value(&options.image_range),
     "a chunk: compute only references A..B-1 (A:B, 0-based, in stereo/fusion.cfg's order)")
    ("overwrite", po::bool_switch(&options.overwrite), "recompute maps that already exist")
    ("help,h", "print this help");
  // clang-format on

  po::options_description all(
      "mvs2 patch_match_stereo: the MVS2 network's depth, normal, confidence and occlusion maps for a COLMAP "
      "dense workspace, where colmap patch_match_stereo writes its own");
  all.add(honoured).add(ignored).add(own);

  po::variables_map vm;
  po::store(po::command_line_parser(argc, argv).options(all).run(), vm);
  if (vm.count("help")) {
    std::cout << "Usage: mvs2 patch_match_stereo --workspace_path DIR [options]\n\n" << all << std::endl;
    return 0;
  }
  if (vm.count("project_path")) StoreProjectFile(vm["project_path"].as<std::string>(), all, vm);
  po::notify(vm);

  options.memory_budget_gb = IfGiven<double>(vm, "memory_budget_gb");
  colmap.pmvs_option_name = IfGiven<std::string>(vm, "pmvs_option_name");
  colmap.config_path = IfGiven<std::string>(vm, "config_path").value_or("");
  colmap.random_seed = IfGiven<int>(vm, "random_seed");
  colmap.gpu_index = IfGiven<std::string>(vm, "PatchMatchStereo.gpu_index");
  colmap.depth_min = IfGiven<double>(vm, "PatchMatchStereo.depth_min");
  colmap.depth_max = IfGiven<double>(vm, "PatchMatchStereo.depth_max");
  colmap.filter = IfGiven<bool>(vm, "PatchMatchStereo.filter");
  colmap.filter_min_triangulation_angle = IfGiven<double>(vm, "PatchMatchStereo.filter_min_triangulation_angle");
  colmap.filter_min_num_consistent = IfGiven<int>(vm, "PatchMatchStereo.filter_min_num_consistent");
  colmap.filter_geom_consistency_max_cost = IfGiven<double>(vm, "PatchMatchStereo.filter_geom_consistency_max_cost");
  colmap.cache_size = IfGiven<double>(vm, "PatchMatchStereo.cache_size");
  colmap.allow_missing_files = vm["PatchMatchStereo.allow_missing_files"].as<bool>();
  colmap.write_consistency_graph = vm["PatchMatchStereo.write_consistency_graph"].as<bool>();
  for (const IgnoredOption& option : kIgnoredOptions) {
    const std::string name = std::string("PatchMatchStereo.") + option.name;
    if (Given(vm, name)) colmap.ignored.push_back(name);
  }

  const PatchMatchStereoSummary summary = RunPatchMatchStereo(options);
  std::cout << "patch_match_stereo: " << summary.num_images << " images";
  if (summary.num_images != summary.num_workspace_references) {
    std::cout << " of " << summary.num_workspace_references;
  }
  std::cout << " (" << summary.num_resumed << " resumed, "
            << summary.skipped.size() << " skipped) in " << Progress::FormatDuration(summary.seconds)
            << ", peak memory " << summary.peak_memory_gb << " GB -> " << options.workspace_path << "/stereo"
            << std::endl;
  return 0;
}

}  // namespace

MVS2_COMMAND(kPatchMatchStereoCommand.name, kPatchMatchStereoCommand.summary, RunPatchMatchStereoCommand);

}  // namespace cli
}  // namespace mvs2
