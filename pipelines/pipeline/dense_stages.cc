// The stages that make the dense result: depth (the network), fusion, mesh (colmap poisson_mesher), report.
#include <sys/resource.h>

#include <filesystem>
#include <optional>

#include "colmap_plugin/colmap_runner.h"
#include "core/error.h"
#include "core/file_io.h"
#include "core/strings.h"
#include "pipelines/patch_match_stereo/patch_match_stereo.h"
#include "pipelines/pipeline/report.h"
#include "pipelines/pipeline/runner.h"
#include "pipelines/stereo_fusion/stereo_fusion.h"

namespace fs = std::filesystem;

namespace mvs2 {
namespace pipeline {

void Pipeline::PrepareDepthMaps(const KeyValues& depth_options) {
  // The maps of an interrupted run are complete files (written atomically) and are reused when that run had
  // these options; any other maps are stale.
  const std::string started = (fs::path(out_) / ".mvs2" / "depth.started").string();
  StageRecord current;
  current.options = depth_options;
  const std::optional<StageRecord> previous = ReadRecord(started);
  if (!previous || previous->options != current.options) {
    for (const char* dir : {"depth_maps", "normal_maps", "confidence_maps", "occlusion_maps"}) {
      RemoveAll(fs::path(out_) / "stereo" / dir);
    }
    WriteRecord(started, current);
  }
}

PatchMatchStereoOptions Pipeline::DepthSettings() const {
  PatchMatchStereoOptions pms;
  pms.workspace_path = out_;
  pms.max_image_size = -1;  // the undistorter already applied it
  pms.geom_consistency = true;
  pms.num_depths = settings_.preset.num_depths;
  pms.num_views = settings_.preset.num_views;
  pms.refine_views = settings_.preset.refine_views;
  pms.refine_wide = settings_.preset.refine_wide;
  pms.weights = settings_.weights;
  pms.device = options_.device;
  pms.num_threads = options_.num_threads;
  pms.memory_budget_gb = options_.memory_budget_gb;
  pms.adapt_iters = options_.adapt_iters;
  pms.mask_path = MasksDir();  // masked pixels never get depth
  pms.verbose = options_.verbose;
  return pms;
}

void Pipeline::RunDepthStage(StageRecord* record) {
  PrepareDepthMaps(record->options);
  // After Slurm's chunks every map is there from the same inputs: this only checks and resumes them.
  const PatchMatchStereoSummary result = RunPatchMatchStereo(DepthSettings());
  for (const std::string& skipped : result.skipped) Note("no depth map for " + skipped);
  for (const std::string& warning : result.warnings) Note("depth: " + warning);
  record->results["depth_maps"] = std::to_string(result.num_images);
  record->results["detail"] = std::to_string(result.num_images) + " depth maps" +
                              (result.num_resumed > 0 ? " (" + std::to_string(result.num_resumed) + " resumed)" : "");
  summary_.num_depth_maps = result.num_images;
}

StereoFusionOptions Pipeline::FusionSettings() {
  StereoFusionOptions fusion;
  fusion.workspace_path = out_;
  fusion.output_path = (fs::path(out_) / "fused.ply").string();
  fusion.input_type = "geometric";
  fusion.fusion = settings_.preset.fusion;
  fusion.filters = settings_.preset.filters;
  fusion.mask_path = MasksDir();
  if (!settings_.bbox.isEmpty()) {
    // As COLMAP's --bbox_path: the box goes to the fusion as a file, kept beside the records.
    const Eigen::AlignedBox3d& b = settings_.bbox;
    fusion.bbox_path = (fs::path(out_) / ".mvs2" / "bbox.txt").string();
    WriteTextFileAtomic(fusion.bbox_path, FormatExact(b.min().x()) + " " + FormatExact(b.min().y()) + " " +
                                              FormatExact(b.min().z()) + "\n" + FormatExact(b.max().x()) + " " +
                                              FormatExact(b.max().y()) + " " + FormatExact(b.max().z()) + "\n");
  }
  return fusion;
}

void Pipeline::RunFusionStage(StageRecord* record) {
  StereoFusionOptions fusion = FusionSettings();
  if (merge_tiles_) {
    // The Slurm jobs fused the tiles (stereo_fusion --tile I/N): merged here into the one-process cloud.
    MergeFusionOptions merge;
    merge.workspace_path = out_;
    merge.output_path = fusion.output_path;
    merge.num_tiles = options_.slurm_num_tiles;
    merge.filters = fusion.filters;
    const MergeFusionSummary merged = RunMergeFusion(merge);
    if (merged.num_points == 0) Note("the fusion kept no points: the depth maps do not agree across views");
    record->results["points"] = std::to_string(merged.num_points);
    record->results["detail"] = std::to_string(merged.num_points) + " points merged from " +
                                std::to_string(merged.num_tiles) + " tiles" +
                                (settings_.bbox.isEmpty() ? "" : " inside the box") +
                                (options_.mask_path.empty() ? "" : ", masked");
    summary_.num_points = merged.num_points;
    return;
  }
  const StereoFusionSummary result = RunStereoFusion(fusion);
  if (result.num_points == 0) Note("the fusion kept no points: the depth maps do not agree across views");
  record->results["points"] = std::to_string(result.num_points);
  record->results["detail"] = std::to_string(result.num_points) + " points from " + std::to_string(result.num_images) +
                              " depth maps" + (settings_.bbox.isEmpty() ? "" : " inside the box") +
                              (options_.mask_path.empty() ? "" : ", masked");
  summary_.num_points = result.num_points;
}

void Pipeline::RunMeshStage(StageRecord* record) {
  const fs::path target = fs::path(out_) / "meshed-poisson.ply";
  RemoveAll(target);
  if (summary_.num_points == 0) {
    Note("no mesh: the fused cloud is empty");
    record->results["detail"] = "skipped: no points";
    return;
  }
  // poisson_mesher writes in place, so it writes a temporary name that is renamed once complete. It runs in
  // OUT/.mvs2, where its own temporaries (PR_XXXXXX, left behind when it is killed) stay inside OUT and are
  // removed before the next mesh.
  const fs::path work = fs::absolute(fs::path(out_) / ".mvs2");
  for (const auto& entry : fs::directory_iterator(work)) {
    if (entry.is_regular_file() && entry.path().filename().string().rfind("PR_", 0) == 0) RemoveAll(entry.path());
  }
  const std::string tmp = (work / "meshed-poisson.tmp.ply").string();
  const std::string log_path = (work / "logs" / "poisson_mesher.log").string();
  try {
    colmap::RunColmapStep(settings_.colmap, "poisson_mesher",
                          {"--log_to_stderr", "1", "--input_path", fs::absolute(fs::path(out_) / "fused.ply").string(),
                           "--output_path", tmp, "--PoissonMeshing.num_threads", "1"},
                          log_path, work.string());
  } catch (const Error& e) {
    throw Error(FirstLine(e.what()));
  }
  MVS2_CHECK(fs::is_regular_file(tmp), "colmap poisson_mesher wrote no mesh (log: " << log_path << ")");
  fs::rename(tmp, target);
  summary_.mesh_path = target.string();
  record->results["detail"] = target.string();
}

void Pipeline::RunReportStage(StageRecord* record) {
  report::ReportInput input;
  input.workspace_path = out_;
  input.image_path = options_.image_path;
  input.num_input_images = static_cast<int>(images_.size());
  input.dropped_images = summary_.dropped_images;
  input.warnings = summary_.notes;
  if (!options_.mask_path.empty()) {
    input.settings.push_back({"masks", options_.mask_path + ": " + std::to_string(summary_.num_masks) + " of " +
                                           std::to_string(summary_.registered_images.size()) +
                                           " registered photos (undistorted into stereo/masks)"});
  }
  if (!settings_.bbox.isEmpty()) {
    const Eigen::AlignedBox3d& b = settings_.bbox;
    input.settings.push_back({"bounding box", "(" + FormatExact(b.min().x()) + ", " + FormatExact(b.min().y()) + ", " +
                                                  FormatExact(b.min().z()) + ") to (" + FormatExact(b.max().x()) +
                                                  ", " + FormatExact(b.max().y()) + ", " + FormatExact(b.max().z()) +
                                                  "), " + (options_.align_to.empty() ? "the model's frame" :
                                                           "the frame of --align_to")});
    input.bbox = b;
  }
  for (const StageResult& stage : summary_.stages) {
    input.stages.push_back({stage.name, stage.ran ? "ran" : "skipped (done before)", stage.seconds, stage.detail});
  }
  input.total_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  input.peak_memory_gb = usage.ru_maxrss / (1024.0 * 1024.0);
  summary_.report_path = (fs::path(out_) / "report.html").string();
  const report::ReportSummary result = report::WriteReport(summary_.report_path, input);
  record->results["detail"] = std::to_string(result.num_views) + " views, " +
                              std::to_string(result.html_bytes / 1024) + " KiB";
}
}  // namespace pipeline
}  // namespace mvs2
