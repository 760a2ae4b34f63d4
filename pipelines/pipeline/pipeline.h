// `mvs2-pipeline IMAGES OUT`: a folder of photos in, a COLMAP dense workspace with a fused point cloud out.
//
// Stages, in order (each records its completion with its options in OUT/.mvs2/NAME.done, written atomically
// after the stage's outputs):
//   check      the photos: image files readable and complete, enough of them, one size (single camera)
//   sfm        colmap feature_extractor, matcher, mapper and image_undistorter (or, with --sparse,
//   undistort  only colmap image_undistorter from the given model)
//   align      with --align_to: the model moved into a reference model's frame by camera centres
//   depth      RunPatchMatchStereo: view selection, depth ranges, network depth, cross-view consistency
//   fusion     RunStereoFusion: OUT/fused.ply + OUT/fused.ply.vis
//   mesh       colmap poisson_mesher (with --mesh): OUT/meshed-poisson.ply
//   report     OUT/report.html
// A rerun skips every stage whose record matches its current options; the first stage whose options changed
// (or that never finished) runs again, and so does every stage after it. A stage's record is removed before
// it starts, so an interrupted run (Ctrl-C, kill) leaves nothing a rerun would trust. OUT/.mvs2/input holds
// the fingerprint of the photos; an OUT made from other photos is refused unless `overwrite`.
#pragma once

#include <array>
#include <optional>
#include <string>
#include <vector>

#include "pipelines/pipeline/presets.h"

namespace mvs2 {

struct PipelineOptions {
  std::string image_path;   // the photos (searched recursively)
  std::string output_path;  // OUT: becomes a COLMAP dense workspace

  // Preset for everything below that is left unset.
  std::string quality = "default";
  std::optional<int> max_image_size;  // -1 = keep the photos' size
  std::optional<int> num_depths;
  std::optional<int> num_views;
  std::optional<int> refine_views;
  std::optional<int> refine_wide;
  std::optional<int> refine_propagation;
  std::optional<int> refine_fallback_views;
  std::optional<bool> refine_polish;
  std::optional<int> filter_views;
  std::optional<double> refine_bilateral;
  std::optional<double> refine_perturb;
  std::optional<int> min_num_pixels;  // fusion: views that must agree on a point

  // Network checkpoint; empty = network::DefaultWeightsPath().
  std::string weights;
  std::string device = "cpu";
  // Self-supervised fine-tuning steps on the scene before predicting (0 = none).
  int adapt_iters = 0;
  // Memory budget of the network in GB (feature cache, chunked cost volumes); mvs2 patch_match_stereo's default
  // (kDefaultMemoryBudgetGb, where the measurements behind it are).
  double memory_budget_gb = 2.5;
  // The memory the depth and fusion stages may use, in GB; unset = MemAvailable (or the cgroup's limit, when
  // tighter). The local executor estimates each stage's need against it and, when the scene does not fit, runs
  // depth in chunks of references and fusion in tiles, in this process (docs/PIPELINE.md, "Memory").
  std::optional<double> max_memory_gb;
  // Also run colmap poisson_mesher.
  bool mesh = false;
  // -1 = all cores.
  int num_threads = -1;

  // SfM (ignored with sparse_path).
  std::string camera_model = "SIMPLE_RADIAL";
  bool single_camera = true;
  // auto | exhaustive | sequential | vocab_tree | spatial (colmap_plugin/colmap_runner.h, docs/PIPELINE.md).
  std::string matcher = "auto";
  // "auto" matches every pair up to this many photos.
  int exhaustive_max_images = 150;
  // A colmap vocabulary tree file for vocab_tree; empty = built from the photos' features in OUT/.mvs2/vocab_tree.
  std::string vocab_tree_path;
  // An existing COLMAP model (folder with cameras/images/points3D, or its parent with 0/): SfM is skipped and
  // the photos are undistorted with this model.
  std::string sparse_path;
  // The colmap executable: a name searched on PATH or a path.
  std::string colmap_binary = "colmap";
  // A model of (some of) the same images in the frame the result should have (ground truth, a georeferenced
  // model): the workspace's model is moved into it by the similarity that best maps its camera centres onto
  // the reference's, before depth, so fused.ply is in that frame. Empty = the SfM frame.
  std::string align_to;

  // Masks of the photos, named as COLMAP names them: MASK_PATH/NAME.png for the photo NAME (sub-folders
  // included); zero pixels are not part of the scene. SfM ignores features there (colmap's
  // --ImageReader.mask_path), the masks are undistorted with the photos into OUT/stereo/masks/NAME.png, the
  // network's depth is cleared where they are zero, and fusion skips those pixels. A photo without a mask is
  // used whole, and a note says which. Empty = no masks.
  std::string mask_path;
  // A box that crops the fused cloud, in the frame of the result (the model's, or --align_to's): a file with
  // "min_x min_y min_z max_x max_y max_z" as COLMAP's --bbox_path, or the six numbers. At most one of the two.
  std::string bbox_path;
  std::optional<std::array<double, 6>> bbox;

  // Start over in an OUT that holds another reconstruction (its stage records and outputs are removed).
  bool overwrite = false;
  // Stop after this stage ("" = run all): check, sfm/undistort, depth, fusion, mesh, report.
  std::string stop_after;
  // Free space OUT must have before each heavy stage, in GB; unset = an estimate from the images' sizes.
  std::optional<double> min_free_space_gb;
  // Fail when fewer than this many images are registered (at least 3).
  int min_registered_images = 3;
  bool verbose = true;

  // Where the work runs (docs/PIPELINE.md, "Slurm"): "local", this process, or "slurm", jobs of a Slurm cluster
  // sharing OUT: SfM as one job, depth as two job arrays of chunks (photometric, then geometric), fusion as an
  // array of tiles, then merge and report (with mesh), each after the last (sbatch --dependency=afterok).
  std::string executor = "local";
  std::string slurm_partition;   // sbatch --partition; empty = the cluster's default
  int slurm_chunk_size = 50;     // references per depth job
  int slurm_num_tiles = 0;       // fusion tiles; 0 = one per 4 chunks of photos (at least 1)
  std::string slurm_args;        // more sbatch arguments, split into words as a shell would, quotes and backslashes
                                 // honoured (e.g. "--mem=8G --time=2:00:00 --comment='two words'")
  double slurm_poll_seconds = 5.0;  // how often the workspace is read while following the jobs
  // Submit and return at once; a later run with the same OUT reports the jobs' progress, or resumes.
  bool detach = false;
  // What one Slurm job runs (set by the job scripts, not by users): sfm, depth_photometric, depth_geometric,
  // fusion_tile, merge or report, and the chunk or tile (slurm_index).
  std::string slurm_task;
  int slurm_index = 0;
  // mvs2-pipeline's own arguments, as given (main.cc), which the jobs run again with their --slurm_task.
  std::vector<std::string> arguments;
};

struct StageResult {
  std::string name;
  bool ran = false;      // false: skipped, its record matched
  double seconds = 0.0;  // of the run that produced the outputs (the recorded one when skipped)
  std::string detail;    // one line, e.g. "16 of 16 images registered"
};

struct PipelineSummary {
  std::vector<StageResult> stages;
  int num_input_images = 0;
  std::vector<std::string> skipped_files;   // non-image files in IMAGES
  std::vector<std::string> registered_images;
  std::vector<std::string> dropped_images;  // not registered by SfM
  std::vector<std::string> notes;           // warnings and notes, also in the report
  // The local executor's memory plan of the stages that ran: estimate against budget, and the path chosen.
  std::vector<std::string> memory;
  int num_masks = 0;                        // registered photos with a mask (--mask_path)
  int num_depth_maps = 0;
  size_t num_points = 0;
  double seconds = 0.0;
  double peak_memory_gb = 0.0;           // this process (getrusage)
  double peak_child_memory_gb = 0.0;     // the largest colmap child
  std::string fused_path, mesh_path, report_path;
  // --executor slurm: one line per phase (job id, tasks, retries), and whether the run detached.
  std::vector<std::string> slurm;
  bool detached = false;
  bool task = false;  // one Slurm job's task (--slurm_task): `slurm` holds its line
};

// Runs (or resumes) the pipeline. Bad input throws mvs2::Error with a one-line message naming the file or
// option and the problem.
PipelineSummary RunPipeline(const PipelineOptions& options);

// The final summary as printed by mvs2-pipeline.
std::string FormatPipelineSummary(const PipelineSummary& summary);

}  // namespace mvs2
