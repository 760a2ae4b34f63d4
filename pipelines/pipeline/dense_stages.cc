// The stages that make the dense result: depth (the network), fusion, mesh (colmap poisson_mesher), report.
#include <sys/resource.h>

#include <algorithm>
#include <filesystem>
#include <optional>

#include "colmap_plugin/colmap_runner.h"
#include "colmap_plugin/sparse_model.h"
#include "colmap_plugin/view_selection.h"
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
  // The view selection of the whole workspace, once, before any chunk (the local executor's and the Slurm
  // jobs'): the chunks then read its lists from stereo/patch-match.cfg instead of each scoring every view pair of
  // the model again, and one process computes the same neighbours from the file as from the model.
  colmap::SelectWorkspaceViews(out_, colmap::ViewSelectionOptions());
}

PatchMatchStereoOptions Pipeline::DepthSettings() const {
  PatchMatchStereoOptions pms;
  pms.workspace_path = out_;
  pms.max_image_size = -1;  // the undistorter already applied it
  pms.geom_consistency = true;
  pms.num_depths = settings_.preset.num_depths;
  pms.num_views = settings_.preset.num_views;
  pms.filter_views = settings_.preset.filter_views;
  pms.refine_views = settings_.preset.refine_views;
  pms.refine_wide = settings_.preset.refine_wide;
  pms.refine_propagation = settings_.preset.refine_propagation;
  pms.refine_fallback_views = settings_.preset.refine_fallback_views;
  pms.refine_polish = settings_.preset.refine_polish;
  pms.refine_bilateral = settings_.preset.refine_bilateral;
  pms.refine_perturb = settings_.preset.refine_perturb;
  pms.weights = settings_.weights;
  pms.device = options_.device;
  pms.num_threads = options_.num_threads;
  pms.memory_budget_gb = options_.memory_budget_gb;
  pms.adapt_iters = options_.adapt_iters;
  pms.mask_path = MasksDir();  // masked pixels never get depth
  pms.verbose = options_.verbose;
  return pms;
}

MemoryPlan Pipeline::PlanStageMemory() const {
  SceneSize scene;
  scene.num_images = std::max<int>(1, static_cast<int>(summary_.registered_images.size()));
  scene.pixels = ViewPixels();
  const fs::path model = colmap::ResolveSparseModelPath((fs::path(out_) / "sparse").string());
  const auto file_bytes = [&](const std::string& name) {
    std::error_code ec;
    for (const char* ext : {".bin", ".txt"}) {
      const fs::path path = model / (name + ext);
      if (fs::is_regular_file(path, ec)) return static_cast<double>(fs::file_size(path, ec));
    }
    return 0.0;
  };
  scene.images_file_bytes = file_bytes("images");
  scene.points_file_bytes = file_bytes("points3D");
  const QualityPreset& p = settings_.preset;
  scene.num_depths = p.num_depths;
  scene.num_views = p.num_views;
  scene.refine_views = p.refine_views;
  scene.refine_wide = p.refine_wide;
  scene.refine_propagation = p.refine_propagation;
  scene.refine_fallback_views = p.refine_fallback_views;
  scene.network_budget_gb = options_.memory_budget_gb;
  scene.min_num_pixels = p.fusion.min_num_pixels;
  return PlanMemory(scene, GetMemoryBudget(options_.max_memory_gb));
}

void Pipeline::RunDepthInChunks(const MemoryPlan& plan, StageRecord* record) {
  // As the Slurm executor's job arrays, one after the other: every chunk's photometric maps first, since a
  // chunk's geometric pass reads those of its sources in other chunks. Each chunk is a whole RunPatchMatchStereo,
  // so its maps and records are written as it goes and an interrupted run resumes chunk by chunk.
  PatchMatchStereoOptions pms = DepthSettings();
  int maps = 0, resumed = 0;
  std::vector<std::string> skipped, warnings;
  for (const bool geometric : {false, true}) {
    for (int c = 0; c < plan.num_chunks; ++c) {
      const int first = c * plan.chunk_size, last = (c + 1) * plan.chunk_size;
      pms.image_range = std::to_string(first) + ":" + std::to_string(last);
      pms.geom_consistency = geometric;
      log() << "depth: " << (geometric ? "geometric" : "photometric") << " pass, chunk " << c + 1 << "/"
            << plan.num_chunks << " (references " << first << " to " << last - 1 << ")" << std::endl;
      const PatchMatchStereoSummary result = RunPatchMatchStereo(pms);
      if (geometric) {
        maps += result.num_images;
        resumed += result.num_resumed;
      }
      // Every chunk reports the skipped images of the whole workspace.
      if (!geometric && c == 0) skipped = result.skipped;
      for (const std::string& warning : result.warnings) {
        if (std::find(warnings.begin(), warnings.end(), warning) == warnings.end()) warnings.push_back(warning);
      }
    }
  }
  for (const std::string& name : skipped) Note("no depth map for " + name);
  for (const std::string& warning : warnings) Note("depth: " + warning);
  record->results["depth_maps"] = std::to_string(maps);
  record->results["detail"] = std::to_string(maps) + " depth maps in " + std::to_string(plan.num_chunks) +
                              " chunks of " + std::to_string(plan.chunk_size) +
                              (resumed > 0 ? " (" + std::to_string(resumed) + " resumed)" : "");
  summary_.num_depth_maps = maps;
}

void Pipeline::RunDepthStage(StageRecord* record) {
  PrepareDepthMaps(record->options);
  if (LocalExecutor()) {
    const MemoryPlan plan = PlanStageMemory();
    summary_.memory.push_back(plan.DepthLine());
    log() << plan.DepthLine() << std::endl;
    if (plan.depth_chunked()) {
      if (options_.adapt_iters == 0) {
        Note(plan.DepthLine());
        RunDepthInChunks(plan, record);
        return;
      }
      // Chunks refuse adaptation (it adapts the weights on the whole scene once).
      Note("depth in one process although it may not fit in memory: --adapt_iters adapts the network on the "
           "whole scene, which chunks cannot do");
    }
  }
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

void Pipeline::RunFusionInTiles(const MemoryPlan& plan, StageRecord* record) {
  // As the Slurm executor's fusion tiles and merge job, one after the other: the tiles unfiltered, the filters
  // (which need the whole cloud) over the merged one. The tiles are intermediate files: those of an earlier
  // partition are removed first, and all of them once merged.
  const StereoFusionOptions fusion = FusionSettings();
  const fs::path tiles_dir = fs::path(out_) / "fusion_tiles";
  RemoveAll(tiles_dir);
  for (int t = 1; t <= plan.num_tiles; ++t) {
    StereoFusionOptions tile = fusion;
    tile.output_path.clear();  // fusion_tiles/tile-I-of-N.ply
    tile.filters = fusion::PointFilterOptions();
    tile.tile_index = t;
    tile.num_tiles = plan.num_tiles;
    const StereoFusionSummary result = RunStereoFusion(tile);
    log() << "fusion: tile " << t << "/" << plan.num_tiles << ": " << result.num_points << " points, "
          << result.num_images - result.stats.num_views_outside_tile << " of " << result.num_images
          << " views see it" << std::endl;
  }
  const MergeFusionSummary merged = MergeFusionTiles(fusion, plan.num_tiles);
  RemoveAll(tiles_dir);
  RecordFusion(merged.num_points, "from " + std::to_string(merged.num_tiles) + " tiles", record);
}

MergeFusionSummary Pipeline::MergeFusionTiles(const StereoFusionOptions& fusion, int num_tiles) {
  MergeFusionOptions merge;
  merge.workspace_path = out_;
  merge.output_path = fusion.output_path;
  merge.num_tiles = num_tiles;
  merge.filters = fusion.filters;
  return RunMergeFusion(merge);
}

void Pipeline::RecordFusion(size_t num_points, const std::string& source, StageRecord* record) {
  if (num_points == 0) Note("the fusion kept no points: the depth maps do not agree across views");
  record->results["points"] = std::to_string(num_points);
  record->results["detail"] = std::to_string(num_points) + " points " + source +
                              (settings_.bbox.isEmpty() ? "" : " inside the box") +
                              (options_.mask_path.empty() ? "" : ", masked");
  summary_.num_points = num_points;
}

void Pipeline::RunFusionStage(StageRecord* record) {
  if (!merge_tiles_ && LocalExecutor()) {
    const MemoryPlan plan = PlanStageMemory();
    summary_.memory.push_back(plan.FusionLine());
    log() << plan.FusionLine() << std::endl;
    if (plan.fusion_tiled()) {
      Note(plan.FusionLine());
      RunFusionInTiles(plan, record);
      return;
    }
  }
  StereoFusionOptions fusion = FusionSettings();
  if (merge_tiles_) {
    // The Slurm jobs fused the tiles (stereo_fusion --tile I/N): merged here into the one-process cloud.
    const MergeFusionSummary merged = MergeFusionTiles(fusion, options_.slurm_num_tiles);
    RecordFusion(merged.num_points, "merged from " + std::to_string(merged.num_tiles) + " tiles", record);
    return;
  }
  const StereoFusionSummary result = RunStereoFusion(fusion);
  RecordFusion(result.num_points, "from " + std::to_string(result.num_images) + " depth maps", record);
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
