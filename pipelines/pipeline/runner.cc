#include "pipelines/pipeline/runner.h"

#include <sys/resource.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <iomanip>
#include <memory>
#include <optional>
#include <set>

#include "colmap_plugin/dense_io.h"
#include "colmap_plugin/sparse_model.h"
#include "core/error.h"
#include "core/file_io.h"
#include "core/hash.h"
#include "core/progress.h"
#include "core/strings.h"
#include "network/default_weights.h"
#include "pipelines/stereo_fusion/stereo_fusion.h"

namespace fs = std::filesystem;

namespace mvs2 {
namespace pipeline {

namespace {

// Every file of the workspace the pipeline writes, relative to OUT (what --overwrite removes).
const char* const kOwnedPaths[] = {".mvs2",     "sfm",           "images",     "sparse",
                                   "stereo",    "fused.ply",     "fused.ply.vis", "meshed-poisson.ply",
                                   "report.html", "run-colmap-geometric.sh", "run-colmap-photometric.sh"};

constexpr double kGb = 1024.0 * 1024.0 * 1024.0;

// Fingerprint of a sparse model folder: every file's name and bytes (stage records of --sparse and --align_to).
std::string ModelHash(const std::string& model) {
  uint64_t hash = Fnv1a64("mvs2-model-v1");
  for (const auto& entry : fs::directory_iterator(model)) {
    if (entry.is_regular_file()) hash = Fnv1a64(entry.path().filename().string() + ReadFile(entry.path().string()), hash);
  }
  return HexDigest(hash);
}

}  // namespace

void Pipeline::Note(const std::string& text) {
  summary_.notes.push_back(text);
  log() << "note: " << text << std::endl;
}

void Pipeline::CheckOptions() {
  const PipelineOptions& o = options_;
  MVS2_CHECK(!o.image_path.empty(), "mvs2-pipeline: the image folder (first argument) is empty");
  MVS2_CHECK(!o.output_path.empty(), "mvs2-pipeline: the output folder (second argument) is empty");
  settings_.preset = GetQualityPreset(o.quality);
  QualityPreset& p = settings_.preset;
  if (o.max_image_size) p.max_image_size = *o.max_image_size;
  if (o.num_depths) p.num_depths = *o.num_depths;
  if (o.num_views) p.num_views = *o.num_views;
  if (o.filter_views) p.filter_views = *o.filter_views;
  if (o.refine_views) p.refine_views = *o.refine_views;
  if (o.refine_wide) p.refine_wide = *o.refine_wide;
  if (o.refine_propagation) p.refine_propagation = *o.refine_propagation;
  if (o.refine_fallback_views) p.refine_fallback_views = *o.refine_fallback_views;
  if (o.refine_polish) p.refine_polish = *o.refine_polish;
  if (o.refine_bilateral) p.refine_bilateral = *o.refine_bilateral;
  if (o.refine_perturb) p.refine_perturb = *o.refine_perturb;
  if (o.min_num_pixels) p.fusion.min_num_pixels = *o.min_num_pixels;
  p.fusion.num_threads = o.num_threads;
  MVS2_CHECK(p.max_image_size == -1 || p.max_image_size >= 32,
             "--max_image_size must be -1 (keep) or at least 32, got " << p.max_image_size);
  MVS2_CHECK(p.num_depths >= 2, "--num_depths must be at least 2, got " << p.num_depths);
  MVS2_CHECK(p.num_views >= 0, "--num_views must be 0 (the weights' group size minus one) or at least 1, got "
                                   << p.num_views);
  MVS2_CHECK(p.filter_views >= -1, "--filter_views must be -1 (every neighbour), 0 (the sources) or more, got "
                                       << p.filter_views);
  MVS2_CHECK(o.num_threads == -1 || o.num_threads >= 1, "--threads must be -1 or positive, got " << o.num_threads);
  MVS2_CHECK(o.adapt_iters >= 0, "--adapt_iters must not be negative, got " << o.adapt_iters);
  MVS2_CHECK(o.min_registered_images >= 3, "min_registered_images must be at least 3, got " << o.min_registered_images);
  MVS2_CHECK(o.device == "cpu" || o.device == "cuda" || o.device.rfind("cuda:", 0) == 0,
             "--device must be cpu or cuda, got '" << o.device << "'");
  if (!o.stop_after.empty()) {
    MVS2_CHECK(std::find(std::begin(kAllStages), std::end(kAllStages), o.stop_after) != std::end(kAllStages),
               "--stop_after must name a stage (check, sfm, undistort, align, depth, fusion, mesh, report), got '"
                   << o.stop_after << "'");
  }
  p.fusion.Check();
  p.filters.Check();
  MVS2_CHECK(o.executor == "local" || o.executor == "slurm",
             "--executor must be local or slurm, got '" << o.executor << "'");
  if (o.max_memory_gb) {
    MVS2_CHECK(std::isfinite(*o.max_memory_gb) && *o.max_memory_gb > 0,
               "--max_memory must be a positive number of GB, got " << *o.max_memory_gb);
  }
  MVS2_CHECK(o.slurm_chunk_size >= 1, "--slurm_chunk_size must be at least 1, got " << o.slurm_chunk_size);
  MVS2_CHECK(o.slurm_num_tiles >= 0, "--slurm_num_tiles must be 0 (automatic) or positive, got " << o.slurm_num_tiles);
  MVS2_CHECK(o.slurm_poll_seconds > 0, "--slurm_poll_seconds must be positive, got " << o.slurm_poll_seconds);
  SplitShellWords(o.slurm_args, "--slurm_args");  // its quoting, checked before any work
  // Concurrent chunks would each adapt the weights (patch_match_stereo refuses it in a chunk).
  MVS2_CHECK(o.executor != "slurm" || o.adapt_iters == 0,
             "--adapt_iters is not supported with --executor slurm (the depth chunks do not adapt)");
  // The tools and the weights before any work: a missing one should not cost an SfM run first.
  settings_.colmap = colmap::FindColmapBinary(o.colmap_binary);
  settings_.weights = o.weights.empty() ? network::DefaultWeightsPath() : o.weights;
  MVS2_CHECK(fs::is_regular_file(settings_.weights),
             "--weights " << settings_.weights << ": the network weights file does not exist");
  settings_.weights_hash = HexDigest(Fnv1a64(ReadFile(settings_.weights)));
  if (!o.sparse_path.empty()) {
    MVS2_CHECK(fs::is_directory(o.sparse_path), "--sparse " << o.sparse_path << ": the model folder does not exist");
  }
  static const char* const kMatchers[] = {"auto", "exhaustive", "sequential", "vocab_tree", "spatial"};
  MVS2_CHECK(std::find(std::begin(kMatchers), std::end(kMatchers), o.matcher) != std::end(kMatchers),
             "--matcher must be auto, exhaustive, sequential, vocab_tree or spatial, got '" << o.matcher << "'");
  MVS2_CHECK(o.exhaustive_max_images >= 2,
             "--exhaustive_max_images must be at least 2, got " << o.exhaustive_max_images);
  if (!o.vocab_tree_path.empty()) {
    MVS2_CHECK(fs::is_regular_file(o.vocab_tree_path),
               "--vocab_tree_path " << o.vocab_tree_path << ": the vocabulary tree file does not exist");
  }
  if (!o.align_to.empty()) {
    MVS2_CHECK(fs::is_directory(o.align_to), "--align_to " << o.align_to << ": the model folder does not exist");
  }
  if (!o.mask_path.empty()) {
    MVS2_CHECK(fs::is_directory(o.mask_path), "--mask_path " << o.mask_path << ": the mask folder does not exist");
  }
  MVS2_CHECK(o.bbox_path.empty() || !o.bbox, "--bbox_path and --bbox both give a box; pass one of them");
  if (!o.bbox_path.empty()) settings_.bbox = ReadBoundingBox(o.bbox_path);
  if (o.bbox) {
    const std::array<double, 6>& b = *o.bbox;
    const Eigen::Vector3d lo(b[0], b[1], b[2]), hi(b[3], b[4], b[5]);
    MVS2_CHECK(lo.allFinite() && hi.allFinite() && (lo.array() <= hi.array()).all(),
               "--bbox: the minimum (" << b[0] << ", " << b[1] << ", " << b[2] << ") must not exceed the maximum ("
                                       << b[3] << ", " << b[4] << ", " << b[5] << ")");
    settings_.bbox = Eigen::AlignedBox3d(lo, hi);
  }
}

double Pipeline::ViewPixels() const {
  double w = max_width_, h = max_height_;
  const int max_size = settings_.preset.max_image_size;
  if (max_size > 0 && std::max(w, h) > max_size) {
    const double s = max_size / std::max(w, h);
    w *= s;
    h *= s;
  }
  return w * h;
}

std::string Pipeline::MasksDir() const {
  return options_.mask_path.empty() ? "" : (fs::path(out_) / "stereo" / "masks").string();
}

std::string Pipeline::MasksHash() const {
  if (options_.mask_path.empty()) return "";
  uint64_t hash = Fnv1a64("mvs2-masks-v1");
  for (const std::string& name : images_) {
    const fs::path mask = fs::path(options_.mask_path) / (name + ".png");
    if (fs::is_regular_file(mask)) hash = Fnv1a64(name + '\n' + ReadFile(mask.string()), hash);
  }
  return HexDigest(hash);
}

std::string Pipeline::FingerprintPhotos(std::vector<std::string>* images, std::vector<std::string>* others) {
  const std::string& dir = options_.image_path;
  MVS2_CHECK(fs::exists(dir), dir << ": the image folder does not exist");
  MVS2_CHECK(fs::is_directory(dir), dir << ": is not a folder (expected a folder of photos)");
  *images = colmap::ListImages(dir);
  const std::set<std::string> image_set(images->begin(), images->end());
  for (const std::string& file : ListFilesRecursive(dir)) {
    if (image_set.count(file) == 0) others->push_back(file);
  }
  MVS2_CHECK(!images->empty(), dir << ": no images found (png, jpg, jpeg, tif, tiff, bmp, ppm, pgm)"
                                   << (others->empty() ? "; the folder is empty"
                                                       : "; it holds only other files: " + JoinStrings(*others, ", ", 5)));
  uint64_t hash = Fnv1a64("mvs2-photos-v1");
  for (const std::string& name : *images) {
    hash = Fnv1a64(name + '\n', hash);
    hash = Fnv1a64(ReadFile((fs::path(dir) / name).string()), hash);
  }
  return HexDigest(hash);
}

void Pipeline::PrepareOutput(const std::string& fingerprint, std::unique_ptr<FileLock>* lock) {
  const fs::path out(out_);
  const fs::path input_record = out / ".mvs2" / "input";
  std::error_code ec;
  if (fs::exists(out) && !fs::is_directory(out)) MVS2_THROW(out_ << ": exists and is not a folder");
  const bool empty = !fs::exists(out) || fs::is_empty(out, ec);
  bool replace = false;
  if (!empty) {
    std::string recorded;
    if (fs::is_regular_file(input_record)) {
      for (const std::string& line : SplitString(ReadFile(input_record.string()), '\n')) {
        if (line.rfind("fingerprint=", 0) == 0) recorded = line.substr(12);
      }
    }
    if (recorded != fingerprint) {
      MVS2_CHECK(options_.overwrite,
                 out_ << ": "
                      << (recorded.empty() ? "is not empty and was not made by mvs2-pipeline"
                                           : "holds a reconstruction of other photos (fingerprint " + recorded +
                                                 ", these photos " + fingerprint + ")")
                      << "; pass --overwrite to replace it, or choose another output folder");
      replace = true;
    }
  }
  // The folder's lock before anything is removed: --overwrite must not pull the work of a running pipeline away
  // from under it (nor its lock, which would let a third one in).
  *lock = LockWorkspace(out_);
  if (replace) {
    log() << "mvs2-pipeline: --overwrite: removing the previous reconstruction in " << out_ << std::endl;
    for (const char* name : kOwnedPaths) {
      if (std::string(name) != ".mvs2") RemoveAll(out / name);
    }
    for (const auto& entry : fs::directory_iterator(out / ".mvs2")) {
      if (entry.path().filename() != "lock") RemoveAll(entry.path());
    }
  }
  // Temporary files of writers that were killed (the lock says no other pipeline is writing here).
  const size_t stale = RemoveStaleTemporaries(out_);
  if (stale > 0) log() << "mvs2-pipeline: removed " << stale << " temporary file(s) of an interrupted run" << std::endl;
  CreateDirectories((out / ".mvs2" / "logs").string());
  WriteTextFileAtomic(input_record.string(),
                      "fingerprint=" + fingerprint + "\nimage_path=" + fs::absolute(options_.image_path).string() + "\n");
}

void Pipeline::ClearDenseWorkspace() {
  // image_undistorter writes its images in place (not atomically): an interrupted run's half images must go.
  for (const char* name : {"images", "sparse", "stereo", "run-colmap-geometric.sh", "run-colmap-photometric.sh",
                           ".mvs2/sparse_unaligned"}) {
    RemoveAll(fs::path(out_) / name);
  }
}

PipelineSummary Pipeline::Run() {
  CheckOptions();
  if (!options_.slurm_task.empty()) return RunSlurmTask();
  const std::string fingerprint = FingerprintPhotos(&images_, &summary_.skipped_files);
  photos_fingerprint_ = fingerprint;
  summary_.num_input_images = static_cast<int>(images_.size());
  if (options_.executor == "slurm") return RunOnSlurm(fingerprint);
  return RunLocally(fingerprint);
}

PipelineSummary Pipeline::RunLocally(const std::string& fingerprint) {
  std::unique_ptr<FileLock> lock;
  PrepareOutput(fingerprint, &lock);
  if (!summary_.skipped_files.empty()) {
    Note("skipped " + std::to_string(summary_.skipped_files.size()) + " non-image file(s) in " + options_.image_path +
         ": " + JoinStrings(summary_.skipped_files, ", ", 20));
  }
  std::vector<Stage> stages = BuildStages(fingerprint);
  return RunStages(stages);
}

std::vector<Pipeline::Stage> Pipeline::BuildStages(const std::string& fingerprint) {
  const QualityPreset& p = settings_.preset;
  const std::string masks_hash = MasksHash();
  const std::string mask_path = options_.mask_path.empty() ? "" : fs::absolute(options_.mask_path).string();
  std::string bbox;
  if (!settings_.bbox.isEmpty()) {
    bbox = FormatExact(settings_.bbox.min().x()) + " " + FormatExact(settings_.bbox.min().y()) + " " +
           FormatExact(settings_.bbox.min().z()) + " " + FormatExact(settings_.bbox.max().x()) + " " +
           FormatExact(settings_.bbox.max().y()) + " " + FormatExact(settings_.bbox.max().z());
  }

  std::vector<Stage> stages;
  stages.push_back({"check", "reading the photos",
                    {{"fingerprint", fingerprint},
                     {"single_camera", std::to_string(options_.single_camera)},
                     {"sparse", options_.sparse_path},
                     {"max_image_size", std::to_string(p.max_image_size)}},
                    [this](StageRecord* r) { CheckImages(r); },
                    [this](const StageRecord& r) { RestoreCheck(r); },
                    nullptr});
  // Bytes on disk: the undistorted copies and the database; per view of W x H, 10 float maps (depth and normals
  // twice, confidence, occlusion) and the fused points.
  auto view_pixels = [this]() { return ViewPixels(); };
  auto needed = [this](double estimate_gb) {
    return options_.min_free_space_gb ? *options_.min_free_space_gb : estimate_gb;
  };
  // The matcher as it will run: "auto" is exhaustive up to --exhaustive_max_images photos, recorded as plain
  // "auto" as the records of earlier versions have it (their OUTs do not rerun SfM); above it the photos
  // themselves (their GPS, their names and a probe of their matches) decide, so only the side of the threshold is
  // recorded. The record names sequential since auto can pick it: the OUTs of versions that could not pick it rerun
  // SfM. A given tree is recorded by its content.
  std::string matcher = options_.matcher, vocab_tree;
  if (matcher == "auto" && static_cast<int>(images_.size()) > options_.exhaustive_max_images) {
    matcher = "auto: spatial, sequential or vocab_tree";
  }
  if (!options_.vocab_tree_path.empty() && (matcher == "vocab_tree" || matcher.rfind("auto:", 0) == 0)) {
    vocab_tree = fs::absolute(options_.vocab_tree_path).string() + " " +
                 HexDigest(Fnv1a64(ReadFile(options_.vocab_tree_path)));
  }
  KeyValues sfm_options = {{"camera_model", options_.camera_model},
                           {"single_camera", std::to_string(options_.single_camera)},
                           {"matcher", matcher}};
  if (!vocab_tree.empty()) sfm_options.push_back({"vocab_tree", vocab_tree});
  for (const auto& entry : KeyValues{{"max_image_size", std::to_string(p.max_image_size)},
                                     {"mask_path", mask_path},
                                     {"masks_hash", masks_hash}}) {
    sfm_options.push_back(entry);
  }
  if (options_.sparse_path.empty()) {
    stages.push_back({"sfm", "structure from motion and undistortion (colmap)", sfm_options,
                      [this](StageRecord* r) { RunSfmStage(r); },
                      [this](const StageRecord& r) { RestoreRegistration(r); },
                      [this, needed]() { return needed(2.0 * image_bytes_ / kGb + 0.2); }});
  } else {
    const std::string model = colmap::ResolveSparseModelPath(options_.sparse_path);
    KeyValues undistort_options = {{"sparse", fs::absolute(model).string()},
                                   {"model_hash", ModelHash(model)},
                                   {"max_image_size", std::to_string(p.max_image_size)},
                                   {"mask_path", mask_path},
                                   {"masks_hash", masks_hash}};
    // A model without 3D points gets them from features matched as SfM matches them (TriangulateKnownPoses):
    // the matcher (and a given tree) then shapes the model. With points it plays no part, and another
    // --matcher reruns nothing.
    if (colmap::ReadSparseModel(model).points3D.empty()) {
      undistort_options.push_back({"matcher", matcher});
      if (!vocab_tree.empty()) undistort_options.push_back({"vocab_tree", vocab_tree});
    }
    stages.push_back({"undistort", "undistortion of the given model (colmap)", undistort_options,
                      [this](StageRecord* r) { RunUndistortStage(r); },
                      [this](const StageRecord& r) { RestoreRegistration(r); },
                      [this, needed]() { return needed(2.0 * image_bytes_ / kGb + 0.1); }});
  }
  std::string reference_hash;
  if (!options_.align_to.empty()) {
    reference_hash = ModelHash(colmap::ResolveSparseModelPath(options_.align_to));
  }
  stages.push_back({"align", options_.align_to.empty() ? "the SfM frame" : "alignment to " + options_.align_to,
                    {{"align_to", options_.align_to.empty() ? "" : fs::absolute(options_.align_to).string()},
                     {"reference_hash", reference_hash}},
                    [this](StageRecord* r) { RunAlignStage(r); },
                    [](const StageRecord&) {},
                    nullptr});
  stages.push_back({"depth", "network depth maps and cross-view consistency",
                    {{"weights", fs::absolute(settings_.weights).string()},
                     {"weights_hash", settings_.weights_hash},
                     {"num_depths", std::to_string(p.num_depths)},
                     {"num_views", std::to_string(p.num_views) +
                                       (p.filter_views != 0 ? ", filter against " + std::to_string(p.filter_views)
                                                            : "")},
                     {"refine", std::to_string(p.refine_views) + " views, wide " + std::to_string(p.refine_wide) +
                                    (p.refine_propagation > 0
                                         ? ", propagation " + std::to_string(p.refine_propagation)
                                         : "") +
                                    (p.refine_fallback_views > 0
                                         ? ", fallback " + std::to_string(p.refine_fallback_views)
                                         : "") +
                                    (p.refine_polish ? ", polish" : "") +
                                    (p.refine_bilateral > 0.0 ? ", bilateral " + FormatExact(p.refine_bilateral)
                                                              : "") +
                                    (p.refine_perturb > 0.0 ? ", perturb " + FormatExact(p.refine_perturb) : "")},
                     {"device", options_.device},
                     {"adapt_iters", std::to_string(options_.adapt_iters)},
                     {"masks_hash", masks_hash},
                     // Depth maps are in the cameras' frames: another alignment (a similarity with a scale)
                     // makes them stale, so the maps of an interrupted run are reused only under the same one.
                     {"align_to", options_.align_to.empty() ? "" : fs::absolute(options_.align_to).string()},
                     {"reference_hash", reference_hash}},
                    [this](StageRecord* r) { RunDepthStage(r); },
                    [this](const StageRecord& r) { summary_.num_depth_maps = std::atoi(r.results.at("depth_maps").c_str()); },
                    [this, needed, view_pixels]() {
                      return needed(summary_.registered_images.size() * view_pixels() * 40.0 / kGb + 0.1);
                    }});
  stages.push_back({"fusion", "fusion into fused.ply",
                    {{"min_num_pixels", std::to_string(p.fusion.min_num_pixels)},
                     {"adaptive_min_num_pixels", std::to_string(p.fusion.adaptive_min_num_pixels)},
                     {"skip_clipped_margin", FormatExact(p.fusion.skip_clipped_margin)},
                     {"skip_flat_std", FormatExact(p.fusion.skip_flat_std)},
                     {"max_reproj_error", FormatExact(p.fusion.max_reproj_error)},
                     {"max_depth_error", FormatExact(p.fusion.max_depth_error)},
                     {"max_normal_error", FormatExact(p.fusion.max_normal_error)},
                     {"min_confidence", FormatExact(p.fusion.min_confidence)},
                     {"two_view_min_confidence", FormatExact(p.fusion.two_view_min_confidence)},
                     {"sor_neighbors", std::to_string(p.filters.sor_neighbors)},
                     {"sor_std_ratio", FormatExact(p.filters.sor_std_ratio)},
                     {"voxel_size", FormatExact(p.filters.voxel_size)},
                     {"masks_hash", masks_hash},
                     {"bbox", bbox}},
                    [this](StageRecord* r) { RunFusionStage(r); },
                    [this](const StageRecord& r) { summary_.num_points = std::stoull(r.results.at("points")); },
                    [this, needed, view_pixels]() {
                      return needed(summary_.registered_images.size() * view_pixels() * 20.0 / kGb + 0.05);
                    }});
  if (options_.mesh) {
    stages.push_back({"mesh", "Poisson mesh (colmap poisson_mesher)",
                      {},
                      [this](StageRecord* r) { RunMeshStage(r); },
                      [this](const StageRecord&) {
                        const fs::path mesh = fs::path(out_) / "meshed-poisson.ply";
                        if (fs::exists(mesh)) summary_.mesh_path = mesh.string();
                      },
                      [needed]() { return needed(0.2); }});
  }
  stages.push_back({"report", "report.html",
                    {{"mesh", std::to_string(options_.mesh)}, {"masks_hash", masks_hash}, {"bbox", bbox}},
                    [this](StageRecord* r) { RunReportStage(r); },
                    [this](const StageRecord&) { summary_.report_path = (fs::path(out_) / "report.html").string(); },
                    nullptr});
  return stages;
}

bool Pipeline::AllRecorded(const std::vector<Stage>& stages) const {
  for (const Stage& stage : stages) {
    const std::optional<StageRecord> record = ReadRecord(RecordPath(out_, stage.name));
    if (!record || record->options != stage.options) return false;
  }
  return true;
}

PipelineSummary Pipeline::RunStages(std::vector<Stage>& stages) {
  bool upstream_ran = false;
  for (size_t s = 0; s < stages.size(); ++s) {
    Stage& stage = stages[s];
    const std::string prefix = "[" + std::to_string(s + 1) + "/" + std::to_string(stages.size()) + "] " + stage.name;
    const std::string record_path = RecordPath(out_, stage.name);
    const std::optional<StageRecord> record = ReadRecord(record_path);
    StageResult result;
    result.name = stage.name;
    if (!upstream_ran && record && record->options == stage.options) {
      stage.restore(*record);
      result.seconds = record->seconds;
      result.detail = record->results.count("detail") ? record->results.at("detail") : "";
      log() << prefix << ": done before, skipped (" << result.detail << ")" << std::endl;
    } else {
      // This stage and every later one are no longer trusted until they finish again.
      const auto first = std::find(std::begin(kAllStages), std::end(kAllStages), stage.name);
      for (auto it = first; it != std::end(kAllStages); ++it) RemoveAll(RecordPath(out_, *it));
      upstream_ran = true;
      if (stage.space_gb) {
        const double need = stage.space_gb(), free = FreeSpaceBytes(out_) / kGb;
        MVS2_CHECK(free >= need, "no space left for the " << stage.name << " stage: " << out_ << " has "
                                                          << std::fixed << std::setprecision(2) << free
                                                          << " GB free, it needs about " << need
                                                          << " GB; free some space or choose another output folder");
      }
      const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
      log() << prefix << ": " << stage.what << " ... (pipeline elapsed " << Progress::FormatDuration(elapsed) << ")"
            << std::endl;
      const auto stage_start = std::chrono::steady_clock::now();
      StageRecord done;
      done.options = stage.options;
      stage.run(&done);
      done.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - stage_start).count();
      WriteRecord(record_path, done);
      result.ran = true;
      result.seconds = done.seconds;
      result.detail = done.results.count("detail") ? done.results.at("detail") : "";
      log() << prefix << ": done in " << Progress::FormatDuration(result.seconds) << " (" << result.detail << ")"
            << std::endl;
    }
    summary_.stages.push_back(result);
    const bool model_stage = stage.name == "sfm" || stage.name == "undistort";
    if (stage.name == options_.stop_after ||
        (model_stage && (options_.stop_after == "sfm" || options_.stop_after == "undistort"))) {
      log() << "mvs2-pipeline: stopped after " << stage.name << " (--stop_after)" << std::endl;
      break;
    }
  }
  const fs::path fused = fs::path(out_) / "fused.ply";
  if (fs::exists(fused) && fs::exists(RecordPath(out_, "fusion"))) summary_.fused_path = fused.string();
  summary_.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  summary_.peak_memory_gb = usage.ru_maxrss / (1024.0 * 1024.0);
  getrusage(RUSAGE_CHILDREN, &usage);
  summary_.peak_child_memory_gb = usage.ru_maxrss / (1024.0 * 1024.0);
  return summary_;
}
}  // namespace pipeline
}  // namespace mvs2
