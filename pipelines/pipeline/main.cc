// `mvs2-pipeline IMAGES OUT [options]`: photos in, a COLMAP dense workspace with fused.ply and report.html out.
#include <array>
#include <cmath>
#include <cstdlib>
#include <exception>
#include <iostream>
#include <optional>
#include <string>

#include <boost/program_options.hpp>

#include "core/error.h"
#include "core/startup.h"
#include "core/strings.h"
#include "pipelines/pipeline/pipeline.h"

namespace po = boost::program_options;

namespace {

const char kUsage[] =
    "Usage: mvs2-pipeline IMAGES OUT [options]\n"
    "Reconstructs a dense coloured point cloud from the photos in IMAGES: structure from motion (colmap),\n"
    "undistortion, MVS2 network depth maps with cross-view consistency, fusion (OUT/fused.ply + .vis),\n"
    "optionally a Poisson mesh (--mesh), and OUT/report.html. Rerunning resumes: finished stages are skipped,\n"
    "a stage whose options changed runs again with every stage after it. See docs/PIPELINE.md.";

// Errors are one line: the first line of the message (colmap failures name their log, which has the rest).
int Fail(const std::string& message, int code) {
  std::cerr << "error: mvs2-pipeline: " << mvs2::FirstLine(message) << std::endl;
  return code;
}

template <typename T>
void SetIfGiven(const po::variables_map& vm, const char* name, std::optional<T>* target) {
  if (vm.count(name)) *target = vm[name].as<T>();
}

}  // namespace

int main(int argc, char** argv) {
  mvs2::InitProcess();
  mvs2::PipelineOptions options;
  int single_camera = 1;
  po::options_description desc("Options");
  // clang-format off
  desc.add_options()
    ("help,h", "print this help")
    ("quality", po::value(&options.quality)->default_value(options.quality),
     "preset: fast | default | high (sets the twelve options below and the fusion's thresholds, docs/PIPELINE.md; explicit values win)")
    ("max_image_size", po::value<int>(), "longest image side for depth (undistorter downscales); -1 = keep")
    ("num_depths", po::value<int>(), "depth planes of the network")
    ("num_views", po::value<int>(), "source views per reference image; 0 = the weights' group size minus one (the presets' choice)")
    ("filter_views", po::value<int>(), "neighbours the geometric filter checks each depth map against (never fewer than its sources); 0 = its sources, -1 = all")
    ("refine_views", po::value<int>(), "photometric refinement of the network's depth at full resolution against this many neighbours; 0 = off (also the wide search)")
    ("refine_wide", po::value<int>(), "the refinement's wide search where the network's depth is not confirmed: depths swept; 0 = off")
    ("refine_propagation", po::value<int>(), "the refinement's patch-match propagation: sweeps in which each pixel tries its neighbours' planes; 0 = off")
    ("refine_fallback_views", po::value<int>(), "then the refinement of the pixels its first neighbours leave unconfirmed against this many more; 0 = off")
    ("refine_polish", po::value<bool>(), "after the propagation, a last local search around every plane it moved a pixel to: 0 | 1")
    ("refine_bilateral", po::value<double>(), "the refinement's bilateral NCC: sigma of its grey weight, 8-bit levels; 0 = plain NCC")
    ("refine_perturb", po::value<double>(), "the propagation's random refinement (perturbed normals) of the planes scoring under this NCC; 0 = off")
    ("min_num_pixels", po::value<int>(), "fusion: views that must agree on a point")
    ("weights", po::value(&options.weights), "network checkpoint (default: models/mvs2_default.pt, $MVS2_WEIGHTS)")
    ("device", po::value(&options.device)->default_value(options.device), "cpu | cuda")
    ("adapt_iters", po::value(&options.adapt_iters)->default_value(options.adapt_iters),
     "self-supervised fine-tuning steps on this scene before predicting")
    ("memory_budget_gb", po::value(&options.memory_budget_gb)->default_value(options.memory_budget_gb),
     "network memory budget (feature cache, chunked cost volumes)")
    ("max_memory", po::value<std::string>(),
     "GB the depth and fusion stages may use (default: MemAvailable, or the cgroup's limit); a scene that does not "
     "fit runs depth in chunks of references and fusion in tiles (docs/PIPELINE.md, \"Memory\")")
    ("mesh", po::bool_switch(&options.mesh), "also write OUT/meshed-poisson.ply (colmap poisson_mesher)")
    ("threads", po::value(&options.num_threads)->default_value(options.num_threads), "-1 = all cores")
    ("camera_model", po::value(&options.camera_model)->default_value(options.camera_model), "COLMAP camera model for SfM")
    ("single_camera", po::value(&single_camera)->default_value(single_camera), "1: one camera for all photos, 0: one per photo")
    ("matcher", po::value(&options.matcher)->default_value(options.matcher),
     "auto | exhaustive | sequential | vocab_tree | spatial (auto: exhaustive up to --exhaustive_max_images photos; "
     "above, spatial when every photo has GPS, else sequential when the names are one numbered sequence and a "
     "probe of a few pairs finds consecutive photos matching and far ones not, else vocab_tree)")
    ("exhaustive_max_images", po::value(&options.exhaustive_max_images)->default_value(options.exhaustive_max_images),
     "auto matcher: match every pair up to this many photos")
    ("vocab_tree_path", po::value(&options.vocab_tree_path),
     "vocab_tree matcher: a colmap vocabulary tree file (default: built from the photos' features)")
    ("sparse", po::value(&options.sparse_path), "existing COLMAP model of these photos: skip SfM")
    ("align_to", po::value(&options.align_to),
     "reference model of the same images: move the result into its frame (similarity of camera centres)")
    ("mask_path", po::value(&options.mask_path),
     "masks of the photos as COLMAP names them, MASK_PATH/NAME.png (zero = not the scene): SfM, depth and fusion skip those pixels")
    ("bbox_path", po::value(&options.bbox_path), "crop the cloud to the box in this file: min_x min_y min_z max_x max_y max_z")
    ("bbox", po::value<std::string>(), "crop the cloud to this box: x0,y0,z0,x1,y1,z1 (the model's frame, or --align_to's)")
    ("colmap_path", po::value(&options.colmap_binary)->default_value(options.colmap_binary), "the colmap executable")
    ("overwrite", po::bool_switch(&options.overwrite), "replace a reconstruction of other photos in OUT")
    ("stop_after", po::value(&options.stop_after), "stop after this stage: check, sfm, align, depth, fusion, mesh, report")
    ("min_free_space_gb", po::value<double>(), "free space required before each heavy stage (default: an estimate)")
    ("quiet", "only the summary and errors")
    ("executor", po::value(&options.executor)->default_value(options.executor),
     "local | slurm: run depth and fusion in jobs of a Slurm cluster that shares OUT (docs/PIPELINE.md)")
    ("slurm_partition", po::value(&options.slurm_partition), "slurm: sbatch --partition")
    ("slurm_chunk_size", po::value(&options.slurm_chunk_size)->default_value(options.slurm_chunk_size),
     "slurm: reference images per depth job")
    ("slurm_num_tiles", po::value(&options.slurm_num_tiles)->default_value(options.slurm_num_tiles),
     "slurm: fusion tiles (0 = one per 4 depth chunks)")
    ("slurm_args", po::value(&options.slurm_args),
     "slurm: more sbatch arguments, split into words as a shell splits them, with its single and double quotes and "
     "backslashes (\"--mem=8G --time=2:00:00 --comment='two words'\")")
    ("slurm_poll_seconds", po::value(&options.slurm_poll_seconds)->default_value(options.slurm_poll_seconds),
     "slurm: how often the workspace is read while following the jobs")
    ("detach", po::bool_switch(&options.detach), "slurm: submit and return; rerun the same command to follow or see the result");
  // clang-format on
  po::options_description hidden;
  hidden.add_options()("images", po::value(&options.image_path))("out", po::value(&options.output_path));
  // What a Slurm job runs (the executor's job scripts pass them).
  hidden.add_options()("slurm_task", po::value(&options.slurm_task))("slurm_index", po::value(&options.slurm_index));
  for (int i = 1; i < argc; ++i) options.arguments.push_back(argv[i]);
  po::options_description all;
  all.add(desc).add(hidden);
  po::positional_options_description positional;
  positional.add("images", 1).add("out", 1);
  po::variables_map vm;
  try {
    po::store(po::command_line_parser(argc, argv).options(all).positional(positional).run(), vm);
    if (vm.count("help")) {
      std::cout << kUsage << "\n\n" << desc << std::endl;
      return 0;
    }
    po::notify(vm);
  } catch (const po::error& e) {
    return Fail(std::string(e.what()) + " (see mvs2-pipeline --help)", 2);
  }
  if (options.image_path.empty() || options.output_path.empty()) {
    return Fail("expected two arguments, IMAGES and OUT (see mvs2-pipeline --help)", 2);
  }
  SetIfGiven(vm, "max_image_size", &options.max_image_size);
  SetIfGiven(vm, "num_depths", &options.num_depths);
  SetIfGiven(vm, "num_views", &options.num_views);
  SetIfGiven(vm, "filter_views", &options.filter_views);
  SetIfGiven(vm, "refine_views", &options.refine_views);
  SetIfGiven(vm, "refine_wide", &options.refine_wide);
  SetIfGiven(vm, "refine_propagation", &options.refine_propagation);
  SetIfGiven(vm, "refine_fallback_views", &options.refine_fallback_views);
  SetIfGiven(vm, "refine_polish", &options.refine_polish);
  SetIfGiven(vm, "refine_bilateral", &options.refine_bilateral);
  SetIfGiven(vm, "refine_perturb", &options.refine_perturb);
  SetIfGiven(vm, "min_num_pixels", &options.min_num_pixels);
  SetIfGiven(vm, "min_free_space_gb", &options.min_free_space_gb);
  if (vm.count("max_memory")) {
    const std::string text = vm["max_memory"].as<std::string>();
    char* end = nullptr;
    const double gb = std::strtod(text.c_str(), &end);
    if (text.empty() || end == nullptr || *end != '\0' || !std::isfinite(gb) || gb <= 0) {
      return Fail("--max_memory '" + text + "': expected a positive number of GB (e.g. 8 or 0.5)", 2);
    }
    options.max_memory_gb = gb;
  }
  if (single_camera != 0 && single_camera != 1) return Fail("--single_camera must be 0 or 1", 2);
  if (vm.count("bbox")) {
    const std::string text = vm["bbox"].as<std::string>();
    const std::vector<std::string> parts = mvs2::SplitString(text, ',');
    std::array<double, 6> box{};
    bool ok = parts.size() == 6;
    for (size_t k = 0; ok && k < 6; ++k) {
      char* end = nullptr;
      box[k] = std::strtod(parts[k].c_str(), &end);
      ok = !parts[k].empty() && end != nullptr && *end == '\0';
    }
    if (!ok) return Fail("--bbox '" + text + "': expected six numbers x0,y0,z0,x1,y1,z1", 2);
    options.bbox = box;
  }
  options.single_camera = single_camera == 1;
  options.verbose = vm.count("quiet") == 0;
  try {
    const mvs2::PipelineSummary summary = mvs2::RunPipeline(options);
    std::cout << mvs2::FormatPipelineSummary(summary) << std::flush;
    return 0;
  } catch (const std::exception& e) {
    return Fail(e.what(), 1);
  }
}
