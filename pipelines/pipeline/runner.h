// The stages of one mvs2-pipeline run and the state they share (internal to pipelines/pipeline/): runner.cc
// orchestrates (options, OUT, the stage list, records and resume), input_stages.cc holds the stages that make
// the model (check, sfm, undistort, align), dense_stages.cc those that make the dense result (depth, fusion,
// mesh, report).
#pragma once

#include <chrono>
#include <functional>
#include <memory>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include <Eigen/Geometry>

#include "colmap_plugin/colmap_runner.h"
#include "core/file_io.h"
#include "pipelines/patch_match_stereo/patch_match_stereo.h"
#include "pipelines/pipeline/memory_plan.h"
#include "pipelines/pipeline/pipeline.h"
#include "pipelines/pipeline/stage_record.h"
#include "pipelines/stereo_fusion/stereo_fusion.h"

namespace mvs2 {
namespace pipeline {

struct Settings {
  QualityPreset preset;
  // The crop of the fused cloud (--bbox_path or --bbox), checked; empty = none.
  Eigen::AlignedBox3d bbox;
  std::string weights;
  std::string weights_hash;
  std::string colmap;
};

class Pipeline {
 public:
  explicit Pipeline(const PipelineOptions& options) : options_(options), out_(options.output_path) {}

  PipelineSummary Run();

 private:
  struct Stage {
    std::string name;
    std::string what;  // shown on the progress line
    KeyValues options;
    std::function<void(StageRecord*)> run;  // fills results
    std::function<void(const StageRecord&)> restore;  // from a record, when skipped
    std::function<double()> space_gb;  // free space needed before it runs; null = no check
  };

  PipelineSummary RunLocally(const std::string& fingerprint);
  std::vector<Stage> BuildStages(const std::string& fingerprint);
  // Runs the stages in order, skipping those whose record matches (until one runs), and returns the summary.
  PipelineSummary RunStages(std::vector<Stage>& stages);
  bool AllRecorded(const std::vector<Stage>& stages) const;
  // --executor slurm (slurm.cc): submits the jobs, follows them from the workspace (or detaches), and prints the
  // summary once the last job is done; RunSlurmTask is what one job runs (--slurm_task).
  PipelineSummary RunOnSlurm(const std::string& fingerprint);
  PipelineSummary RunSlurmTask();
  // The depth stage's settings (RunDepthStage and the chunks), and its start: maps of other options removed.
  PatchMatchStereoOptions DepthSettings() const;
  void PrepareDepthMaps(const KeyValues& depth_options);
  // The fusion stage's settings (RunFusionStage and the tiles).
  StereoFusionOptions FusionSettings();
  void CheckOptions();
  // Checks OUT against the photos, takes OUT's lock (into `lock`) and only then, with --overwrite, removes the
  // previous reconstruction.
  void PrepareOutput(const std::string& fingerprint, std::unique_ptr<FileLock>* lock);
  std::string FingerprintPhotos(std::vector<std::string>* images, std::vector<std::string>* others);
  void CheckImages(StageRecord* record);
  void RestoreCheck(const StageRecord& record);
  // The colmap driver's settings from the pipeline's options (SfM and the known-pose triangulation).
  colmap::SfmOptions SfmSettings();
  void RunSfmStage(StageRecord* record);
  void RunUndistortStage(StageRecord* record);
  void RestoreRegistration(const StageRecord& record);
  // With --mask_path: the masks of the registered photos undistorted as image_undistorter undistorted the
  // photos (colmap itself, from `model_path`, the model before undistortion) into OUT/stereo/masks/NAME.png.
  void UndistortMasks(const std::string& model_path, StageRecord* record);
  // Hash of the masks of the photos (names and bytes); "" without --mask_path.
  std::string MasksHash() const;
  // OUT/stereo/masks, or "" without --mask_path.
  std::string MasksDir() const;
  void RunAlignStage(StageRecord* record);
  // Pixels of the largest photo after the undistorter's max_image_size.
  double ViewPixels() const;
  // This process runs the stages itself (--executor local), not as a Slurm job or for one.
  bool LocalExecutor() const { return options_.executor == "local" && options_.slurm_task.empty(); }
  // The local executor's memory plan of the depth and fusion stages (memory_plan.h), from the workspace's model.
  MemoryPlan PlanStageMemory() const;
  // The depth stage as chunks of references (both passes), the fusion stage as tiles then their merge.
  void RunDepthInChunks(const MemoryPlan& plan, StageRecord* record);
  void RunFusionInTiles(const MemoryPlan& plan, StageRecord* record);
  // merge_fusion of the tiles fusion_tiles/tile-I-of-N.ply into the fusion's output, its filters over the whole.
  MergeFusionSummary MergeFusionTiles(const StereoFusionOptions& fusion, int num_tiles);
  // The fusion stage's results: "N points SOURCE[ inside the box][, masked]", and a note when there are none.
  void RecordFusion(size_t num_points, const std::string& source, StageRecord* record);
  void RunDepthStage(StageRecord* record);
  void RunFusionStage(StageRecord* record);
  void RunMeshStage(StageRecord* record);
  void RunReportStage(StageRecord* record);
  void ClearDenseWorkspace();
  void Note(const std::string& text);
  std::ostream& log() { return options_.verbose ? std::cout : null_; }

  // The fusion stage merges the tiles of the Slurm jobs (fusion_tiles/) instead of fusing the scene.
  bool merge_tiles_ = false;
  PipelineOptions options_;
  std::string out_;
  Settings settings_;
  PipelineSummary summary_;
  std::vector<std::string> images_;  // the photos, relative names
  std::string photos_fingerprint_;   // their names and bytes (FingerprintPhotos)
  int max_width_ = 0, max_height_ = 0;
  double image_bytes_ = 0;
  std::chrono::steady_clock::time_point start_ = std::chrono::steady_clock::now();
  std::ostringstream null_;
};

}  // namespace pipeline
}  // namespace mvs2
