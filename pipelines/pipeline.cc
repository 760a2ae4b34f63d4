#include "pipelines/pipeline.h"

#include <fcntl.h>
#include <sys/file.h>
#include <sys/resource.h>
#include <sys/statvfs.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iomanip>
#include <iostream>
#include <map>
#include <set>
#include <sstream>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "colmap_plugin/alignment.h"
#include "colmap_plugin/colmap_runner.h"
#include "colmap_plugin/dense_io.h"
#include "colmap_plugin/sparse_model.h"
#include "core/error.h"
#include "core/hash.h"
#include "core/file_io.h"
#include "core/progress.h"
#include "network/default_weights.h"
#include "pipelines/patch_match_stereo.h"
#include "pipelines/report.h"
#include "pipelines/stereo_fusion.h"

namespace fs = std::filesystem;

namespace mvs2 {

QualityPreset GetQualityPreset(const std::string& name) {
  QualityPreset preset;
  preset.name = name;
  // Sources: the weights' own group size (num_views 0). D: on the held-out scenes of bench/run_depth_bench.sh
  // (sources 2) the shipped weights, trained at D = 48, score Abs Rel 0.076 / 0.065 / 0.061 / 0.064 at D = 48 /
  // 64 / 96 / 128, and 4 sources instead of 2 nearly double the error (docs/BENCHMARKS.md, "Depth").
  if (name == "fast") {
    preset.max_image_size = 800;
    preset.num_depths = 64;
    preset.num_views = 0;
    preset.fusion.min_num_pixels = 2;
  } else if (name == "default") {
    preset.max_image_size = 1600;
    preset.num_depths = 96;
    preset.num_views = 0;
    preset.fusion.min_num_pixels = 3;
  } else if (name == "high") {
    preset.max_image_size = 2400;
    preset.num_depths = 128;
    preset.num_views = 0;
    preset.fusion.min_num_pixels = 3;
    preset.fusion.max_reproj_error = 1.0;
    preset.filters.sor_neighbors = 16;
    preset.filters.sor_std_ratio = 3.0;
  } else {
    MVS2_THROW("--quality must be fast, default or high, got '" << name << "'");
  }
  return preset;
}

namespace {

// Every file of the workspace the pipeline writes, relative to OUT (what --overwrite removes).
const char* const kOwnedPaths[] = {".mvs2",     "sfm",           "images",     "sparse",
                                   "stereo",    "fused.ply",     "fused.ply.vis", "meshed-poisson.ply",
                                   "report.html", "run-colmap-geometric.sh", "run-colmap-photometric.sh"};
// All stage names in order; records of a stage and of every later one are removed before it runs.
const char* const kAllStages[] = {"check", "sfm", "undistort", "align", "depth", "fusion", "mesh", "report"};

constexpr double kGb = 1024.0 * 1024.0 * 1024.0;

// Fingerprint of a sparse model folder: every file's name and bytes (stage records of --sparse and --align_to).
std::string ModelHash(const std::string& model) {
  uint64_t hash = Fnv1a64("mvs2-model-v1");
  for (const auto& entry : fs::directory_iterator(model)) {
    if (entry.is_regular_file()) hash = Fnv1a64(entry.path().filename().string() + ReadFile(entry.path().string()), hash);
  }
  return HexDigest(hash);
}

std::string Join(const std::vector<std::string>& items, const std::string& sep, size_t max_items = 0) {
  std::string out;
  for (size_t i = 0; i < items.size(); ++i) {
    if (max_items > 0 && i == max_items) {
      out += sep + "and " + std::to_string(items.size() - max_items) + " more";
      break;
    }
    if (i > 0) out += sep;
    out += items[i];
  }
  return out;
}

std::vector<std::string> Split(const std::string& text, char sep) {
  std::vector<std::string> items;
  if (text.empty()) return items;
  std::string item;
  std::istringstream in(text);
  while (std::getline(in, item, sep)) items.push_back(item);
  return items;
}

std::string FormatDouble(double value) {
  std::ostringstream out;
  out << std::setprecision(17) << value;
  return out.str();
}

// ---------------------------------------------------------------------------------------------------------------
// Image checks: a file that ends before its format says it does is truncated, even when a decoder (libjpeg)
// would fill in the missing rows with grey and carry on.

// Walks the JPEG segments to the end-of-image marker; entropy-coded data after each SOS is scanned for the next
// marker. Data after EOI (e.g. an appended video) is allowed.
bool JpegIsComplete(const std::string& b, std::string* why) {
  const size_t n = b.size();
  auto byte = [&](size_t i) { return static_cast<uint8_t>(b[i]); };
  if (n < 4 || byte(0) != 0xFF || byte(1) != 0xD8) {
    *why = "not a JPEG file (no start-of-image marker)";
    return false;
  }
  size_t pos = 2;
  while (pos < n) {
    if (byte(pos) != 0xFF) {
      *why = "corrupt JPEG data (expected a marker at byte " + std::to_string(pos) + ")";
      return false;
    }
    while (pos < n && byte(pos) == 0xFF) ++pos;
    if (pos >= n) break;
    const uint8_t marker = byte(pos++);
    if (marker == 0xD9) return true;
    if (marker == 0x01 || (marker >= 0xD0 && marker <= 0xD7)) continue;
    if (pos + 2 > n) break;
    const size_t length = (size_t(byte(pos)) << 8) | byte(pos + 1);
    if (length < 2) {
      *why = "corrupt JPEG segment length at byte " + std::to_string(pos);
      return false;
    }
    if (pos + length > n) break;
    pos += length;
    if (marker == 0xDA) {
      while (pos + 1 < n && !(byte(pos) == 0xFF && byte(pos + 1) != 0x00 &&
                              !(byte(pos + 1) >= 0xD0 && byte(pos + 1) <= 0xD7))) {
        ++pos;
      }
      if (pos + 1 >= n) break;
    }
  }
  *why = "truncated: the file ends after " + std::to_string(n) + " bytes, before the JPEG end-of-image marker";
  return false;
}

// Walks the PNG chunks to IEND.
bool PngIsComplete(const std::string& b, std::string* why) {
  static const char kSignature[] = "\x89PNG\r\n\x1a\n";
  if (b.size() < 8 || b.compare(0, 8, kSignature, 8) != 0) {
    *why = "not a PNG file (bad signature)";
    return false;
  }
  size_t pos = 8;
  while (pos + 8 <= b.size()) {
    const size_t length = (size_t(uint8_t(b[pos])) << 24) | (size_t(uint8_t(b[pos + 1])) << 16) |
                          (size_t(uint8_t(b[pos + 2])) << 8) | size_t(uint8_t(b[pos + 3]));
    if (b.compare(pos + 4, 4, "IEND") == 0) return true;
    pos += 12 + length;
  }
  *why = "truncated: the file ends after " + std::to_string(b.size()) + " bytes, before the PNG IEND chunk";
  return false;
}

struct ImageInfo {
  std::string name;
  int width = 0;
  int height = 0;
};

// Every regular, non-hidden file under `dir`, relative, '/'-separated, sorted.
std::vector<std::string> ListAllFiles(const std::string& dir) {
  std::vector<std::string> files;
  for (auto it = fs::recursive_directory_iterator(dir, fs::directory_options::follow_directory_symlink);
       it != fs::recursive_directory_iterator(); ++it) {
    const std::string leaf = it->path().filename().string();
    if (!leaf.empty() && leaf[0] == '.') {
      if (it->is_directory()) it.disable_recursion_pending();
      continue;
    }
    if (it->is_regular_file()) files.push_back(fs::relative(it->path(), dir).generic_string());
  }
  std::sort(files.begin(), files.end());
  return files;
}

// ---------------------------------------------------------------------------------------------------------------
// Stage records: OUT/.mvs2/NAME.done, "option.KEY=VALUE" lines (what the stage depended on), then
// "result.KEY=VALUE" lines (what the summary needs when the stage is skipped next time), "seconds=".

using KeyValues = std::vector<std::pair<std::string, std::string>>;

struct StageRecord {
  KeyValues options;
  std::map<std::string, std::string> results;
  double seconds = 0.0;
};

std::string RecordPath(const std::string& out, const std::string& stage) {
  return (fs::path(out) / ".mvs2" / (stage + ".done")).string();
}

std::optional<StageRecord> ReadRecord(const std::string& path) {
  std::ifstream in(path);
  if (!in.is_open()) return std::nullopt;
  StageRecord record;
  std::string line;
  bool complete = false;
  while (std::getline(in, line)) {
    const size_t eq = line.find('=');
    if (eq == std::string::npos) continue;
    const std::string key = line.substr(0, eq), value = line.substr(eq + 1);
    if (key.rfind("option.", 0) == 0) record.options.emplace_back(key.substr(7), value);
    else if (key.rfind("result.", 0) == 0) record.results[key.substr(7)] = value;
    else if (key == "seconds") record.seconds = std::atof(value.c_str());
    else if (key == "end") complete = true;
  }
  // Records are written atomically; a record without its last line is not one this code wrote.
  if (!complete) return std::nullopt;
  return record;
}

void WriteRecord(const std::string& path, const StageRecord& record) {
  std::ostringstream text;
  for (const auto& kv : record.options) text << "option." << kv.first << "=" << kv.second << "\n";
  for (const auto& kv : record.results) text << "result." << kv.first << "=" << kv.second << "\n";
  text << "seconds=" << FormatDouble(record.seconds) << "\nend=1\n";
  WriteTextFileAtomic(path, text.str());
}

// ---------------------------------------------------------------------------------------------------------------

double FreeSpaceGb(const std::string& path) {
  struct statvfs info {};
  MVS2_CHECK(::statvfs(path.c_str(), &info) == 0, path << ": cannot query free space: " << std::strerror(errno));
  return static_cast<double>(info.f_bavail) * info.f_frsize / kGb;
}

void RemovePath(const fs::path& path) {
  std::error_code ec;
  fs::remove_all(path, ec);
  MVS2_CHECK(!ec, path.string() << ": cannot remove: " << ec.message());
}

// Holds an exclusive lock on OUT/.mvs2/lock for the life of the run: two pipelines in one folder would
// overwrite each other's files.
class FolderLock {
 public:
  explicit FolderLock(const std::string& out) {
    const std::string path = (fs::path(out) / ".mvs2" / "lock").string();
    fd_ = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
    MVS2_CHECK(fd_ >= 0, path << ": cannot open the lock file: " << std::strerror(errno));
    if (::flock(fd_, LOCK_EX | LOCK_NB) != 0) {
      ::close(fd_);
      MVS2_THROW(out << ": another mvs2-pipeline is running in this folder (" << path << " is locked)");
    }
  }
  ~FolderLock() {
    if (fd_ >= 0) ::close(fd_);
  }
  FolderLock(const FolderLock&) = delete;
  FolderLock& operator=(const FolderLock&) = delete;

 private:
  int fd_ = -1;
};

// The first line of an error message: colmap failures append their log's tail, which stays in the log.
std::string FirstLine(const std::string& message) { return message.substr(0, message.find('\n')); }

struct Settings {
  QualityPreset preset;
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

  void CheckOptions();
  void PrepareOutput(const std::string& fingerprint);
  std::string FingerprintPhotos(std::vector<std::string>* images, std::vector<std::string>* others);
  void CheckImages(StageRecord* record);
  void RestoreCheck(const StageRecord& record);
  // The colmap driver's settings from the pipeline's options (SfM and the known-pose triangulation).
  colmap::SfmOptions SfmSettings();
  void RunSfmStage(StageRecord* record);
  void RunUndistortStage(StageRecord* record);
  void RestoreRegistration(const StageRecord& record);
  void RunAlignStage(StageRecord* record);
  void RunDepthStage(StageRecord* record);
  void RunFusionStage(StageRecord* record);
  void RunMeshStage(StageRecord* record);
  void RunReportStage(StageRecord* record);
  void ClearDenseWorkspace();
  void Note(const std::string& text);
  std::ostream& log() { return options_.verbose ? std::cout : null_; }

  PipelineOptions options_;
  std::string out_;
  Settings settings_;
  PipelineSummary summary_;
  std::vector<std::string> images_;  // the photos, relative names
  int max_width_ = 0, max_height_ = 0;
  double image_bytes_ = 0;
  std::chrono::steady_clock::time_point start_ = std::chrono::steady_clock::now();
  std::ostringstream null_;
};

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
  if (o.min_num_pixels) p.fusion.min_num_pixels = *o.min_num_pixels;
  p.fusion.num_threads = o.num_threads;
  MVS2_CHECK(p.max_image_size == -1 || p.max_image_size >= 32,
             "--max_image_size must be -1 (keep) or at least 32, got " << p.max_image_size);
  MVS2_CHECK(p.num_depths >= 2, "--num_depths must be at least 2, got " << p.num_depths);
  MVS2_CHECK(p.num_views >= 0, "--num_views must be 0 (the weights' group size minus one) or at least 1, got "
                                   << p.num_views);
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
  // The tools and the weights before any work: a missing one should not cost an SfM run first.
  settings_.colmap = colmap::FindColmapBinary(o.colmap_binary);
  settings_.weights = o.weights.empty() ? network::DefaultWeightsPath() : o.weights;
  MVS2_CHECK(fs::is_regular_file(settings_.weights),
             "--weights " << settings_.weights << ": the network weights file does not exist");
  settings_.weights_hash = HexDigest(Fnv1a64(ReadFile(settings_.weights)));
  if (!o.sparse_path.empty()) {
    MVS2_CHECK(fs::is_directory(o.sparse_path), "--sparse " << o.sparse_path << ": the model folder does not exist");
  }
  if (!o.align_to.empty()) {
    MVS2_CHECK(fs::is_directory(o.align_to), "--align_to " << o.align_to << ": the model folder does not exist");
  }
}

std::string Pipeline::FingerprintPhotos(std::vector<std::string>* images, std::vector<std::string>* others) {
  const std::string& dir = options_.image_path;
  MVS2_CHECK(fs::exists(dir), dir << ": the image folder does not exist");
  MVS2_CHECK(fs::is_directory(dir), dir << ": is not a folder (expected a folder of photos)");
  *images = colmap::ListImages(dir);
  const std::set<std::string> image_set(images->begin(), images->end());
  for (const std::string& file : ListAllFiles(dir)) {
    if (image_set.count(file) == 0) others->push_back(file);
  }
  MVS2_CHECK(!images->empty(), dir << ": no images found (png, jpg, jpeg, tif, tiff, bmp, ppm, pgm)"
                                   << (others->empty() ? "; the folder is empty"
                                                       : "; it holds only other files: " + Join(*others, ", ", 5)));
  uint64_t hash = Fnv1a64("mvs2-photos-v1");
  for (const std::string& name : *images) {
    hash = Fnv1a64(name + '\n', hash);
    hash = Fnv1a64(ReadFile((fs::path(dir) / name).string()), hash);
  }
  return HexDigest(hash);
}

void Pipeline::PrepareOutput(const std::string& fingerprint) {
  const fs::path out(out_);
  const fs::path input_record = out / ".mvs2" / "input";
  std::error_code ec;
  if (fs::exists(out) && !fs::is_directory(out)) MVS2_THROW(out_ << ": exists and is not a folder");
  const bool empty = !fs::exists(out) || fs::is_empty(out, ec);
  if (!empty) {
    std::string recorded;
    if (fs::is_regular_file(input_record)) {
      for (const std::string& line : Split(ReadFile(input_record.string()), '\n')) {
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
      log() << "mvs2-pipeline: --overwrite: removing the previous reconstruction in " << out_ << std::endl;
      for (const char* name : kOwnedPaths) RemovePath(out / name);
    }
  }
  CreateDirectories((out / ".mvs2" / "logs").string());
  WriteTextFileAtomic(input_record.string(),
                      "fingerprint=" + fingerprint + "\nimage_path=" + fs::absolute(options_.image_path).string() + "\n");
}

void Pipeline::CheckImages(StageRecord* record) {
  const std::string& dir = options_.image_path;
  const size_t first_note = summary_.notes.size();  // notes from here on are recorded with the stage
  std::vector<std::string> problems;
  std::vector<ImageInfo> infos;
  Progress progress("reading images", images_.size());
  for (const std::string& name : images_) {
    const std::string path = (fs::path(dir) / name).string();
    const std::string bytes = ReadFile(path);
    std::string ext = fs::path(name).extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
    std::string why;
    bool ok = true;
    if (ext == ".jpg" || ext == ".jpeg") ok = JpegIsComplete(bytes, &why);
    else if (ext == ".png") ok = PngIsComplete(bytes, &why);
    cv::Mat image;
    if (ok) {
      const cv::Mat buffer(1, static_cast<int>(bytes.size()), CV_8U, const_cast<char*>(bytes.data()));
      image = cv::imdecode(buffer, cv::IMREAD_COLOR | cv::IMREAD_IGNORE_ORIENTATION);
      if (image.empty()) {
        ok = false;
        why = bytes.empty() ? "empty file" : "cannot be decoded (corrupt or unsupported image data)";
      }
    }
    if (!ok) {
      problems.push_back(path + " (" + why + ")");
    } else {
      infos.push_back({name, image.cols, image.rows});
      image_bytes_ += bytes.size();
    }
    progress.Step(name);
  }
  progress.Finish();
  MVS2_CHECK(problems.empty(), problems.size() << " unreadable image(s): " << Join(problems, "; ", 5)
                                               << "; remove or replace them");
  MVS2_CHECK(images_.size() >= 3, dir << ": found " << images_.size()
                                      << " image(s); multi-view stereo needs at least 3 photos of the scene");

  std::map<std::pair<int, int>, std::vector<std::string>> by_size;
  for (const ImageInfo& info : infos) {
    by_size[{info.width, info.height}].push_back(info.name);
    max_width_ = std::max(max_width_, info.width);
    max_height_ = std::max(max_height_, info.height);
  }
  if (by_size.size() > 1 && options_.single_camera && options_.sparse_path.empty()) {
    std::vector<std::string> sizes;
    for (const auto& entry : by_size) {
      sizes.push_back(std::to_string(entry.first.first) + "x" + std::to_string(entry.first.second) + " (" +
                      std::to_string(entry.second.size()) + ", e.g. " + entry.second.front() + ")");
    }
    MVS2_THROW(dir << ": the images have " << by_size.size() << " different sizes: " << Join(sizes, ", ", 4)
                   << "; one shared camera needs one size: pass --single_camera 0 (a camera per image) or resize them");
  }
  const int max_size = settings_.preset.max_image_size;
  std::vector<std::string> large;
  for (const ImageInfo& info : infos) {
    if (max_size > 0 && std::max(info.width, info.height) > max_size) {
      large.push_back(info.name + " " + std::to_string(info.width) + "x" + std::to_string(info.height));
    }
  }
  if (!large.empty()) {
    Note(std::to_string(large.size()) + " image(s) larger than --max_image_size " + std::to_string(max_size) +
         " (" + Join(large, ", ", 3) + "): the undistorter downscales them to " + std::to_string(max_size) +
         " pixels on the longest side, which bounds the network's memory");
  }
  record->results["images"] = Join(images_, "\t");
  record->results["skipped_files"] = Join(summary_.skipped_files, "\t");
  record->results["notes"] =
      Join(std::vector<std::string>(summary_.notes.begin() + first_note, summary_.notes.end()), "\t");
  record->results["max_width"] = std::to_string(max_width_);
  record->results["max_height"] = std::to_string(max_height_);
  record->results["image_bytes"] = FormatDouble(image_bytes_);
  record->results["detail"] = std::to_string(images_.size()) + " images, up to " + std::to_string(max_width_) + "x" +
                              std::to_string(max_height_);
}

void Pipeline::RestoreCheck(const StageRecord& record) {
  max_width_ = std::atoi(record.results.at("max_width").c_str());
  max_height_ = std::atoi(record.results.at("max_height").c_str());
  image_bytes_ = std::atof(record.results.at("image_bytes").c_str());
  for (const std::string& note : Split(record.results.at("notes"), '\t')) Note(note);
}

void Pipeline::ClearDenseWorkspace() {
  // image_undistorter writes its images in place (not atomically): an interrupted run's half images must go.
  for (const char* name : {"images", "sparse", "stereo", "run-colmap-geometric.sh", "run-colmap-photometric.sh",
                           ".mvs2/sparse_unaligned"}) {
    RemovePath(fs::path(out_) / name);
  }
}

colmap::SfmOptions Pipeline::SfmSettings() {
  colmap::SfmOptions sfm;
  sfm.colmap_binary = settings_.colmap;
  sfm.camera_model = options_.camera_model;
  sfm.single_camera = options_.single_camera;
  sfm.matcher = options_.matcher;
  sfm.max_image_size = settings_.preset.max_image_size;
  sfm.num_threads = options_.num_threads;
  if (!options_.verbose) sfm.progress.stream = &null_;
  return sfm;
}

void Pipeline::RunSfmStage(StageRecord* record) {
  ClearDenseWorkspace();
  const colmap::SfmOptions sfm = SfmSettings();
  colmap::SfmResult result;
  try {
    result = colmap::RunSfm(options_.image_path, out_, sfm);
  } catch (const Error& e) {
    const std::string message = e.what();
    // colmap 3.8's mapper exits with an error when no image pair matches ("failed to create sparse model").
    const bool no_model = message.find("registered no images") != std::string::npos ||
                          (message.find("colmap mapper failed") != std::string::npos &&
                           (fs::is_empty(fs::path(out_) / "sfm" / "sparse") ||
                            message.find("failed to create sparse model") != std::string::npos));
    if (no_model) {
      MVS2_THROW("SfM could not register any of the " << images_.size() << " images of " << options_.image_path
                                                      << " (" << Join(images_, ", ", 8)
                                                      << "): they share too few features (log: " << out_
                                                      << "/sfm/logs)");
    }
    throw Error(FirstLine(message));
  }
  log() << colmap::FormatSfmResult(result);
  const int registered = static_cast<int>(result.registered_images.size());
  MVS2_CHECK(registered >= options_.min_registered_images,
             "SfM registered only " << registered << " of " << result.input_images.size() << " images ("
                                    << Join(result.registered_images, ", ", 8)
                                    << "); could not register: " << Join(result.dropped_images, ", ", 20)
                                    << "; at least " << options_.min_registered_images << " are needed");
  record->results["registered"] = Join(result.registered_images, "\t");
  record->results["dropped"] = Join(result.dropped_images, "\t");
  record->results["detail"] = std::to_string(registered) + " of " + std::to_string(result.input_images.size()) +
                              " images registered";
  RestoreRegistration(*record);
}

void Pipeline::RunUndistortStage(StageRecord* record) {
  ClearDenseWorkspace();
  const std::string model_path = colmap::ResolveSparseModelPath(options_.sparse_path);
  const colmap::Reconstruction model = colmap::ReadSparseModel(model_path);
  std::vector<std::string> registered, missing;
  const std::set<std::string> photos(images_.begin(), images_.end());
  for (const colmap::Image& image : model.images) {
    registered.push_back(image.name);
    if (photos.count(image.name) == 0) missing.push_back(image.name);
  }
  MVS2_CHECK(missing.empty(), "--sparse " << model_path << ": " << missing.size() << " image(s) of the model are not in "
                                         << options_.image_path << ": " << Join(missing, ", ", 8));
  MVS2_CHECK(static_cast<int>(registered.size()) >= options_.min_registered_images,
             "--sparse " << model_path << ": the model has " << registered.size() << " registered image(s), at least "
                         << options_.min_registered_images << " are needed");
  std::sort(registered.begin(), registered.end());
  std::vector<std::string> dropped;
  std::set_difference(images_.begin(), images_.end(), registered.begin(), registered.end(), std::back_inserter(dropped));
  // Known poses without 3D points: the depth ranges and the view selection need points, so they are
  // triangulated first with the poses held (colmap point_triangulator), as COLMAP's FAQ does it.
  std::string undistort_from = model_path;
  std::string triangulated_note;
  if (model.points3D.empty()) {
    try {
      undistort_from = colmap::TriangulateKnownPoses(options_.image_path, model_path,
                                                     (fs::path(out_) / "sfm" / "known_poses").string(), SfmSettings());
    } catch (const Error& e) {
      throw Error("--sparse " + model_path + ": the model has no 3D points and triangulating them failed: " +
                  FirstLine(e.what()));
    }
    const size_t points = colmap::ReadSparseModel(undistort_from).points3D.size();
    triangulated_note = ", " + std::to_string(points) + " points triangulated with its poses held";
    Note("--sparse " + model_path + " has no 3D points: " + std::to_string(points) +
         " triangulated from the photos with its poses and cameras held (colmap point_triangulator)");
  }
  const std::string log_path = (fs::path(out_) / ".mvs2" / "logs" / "image_undistorter.log").string();
  try {
    colmap::RunColmapStep(settings_.colmap, "image_undistorter",
                          {"--log_to_stderr", "1", "--image_path", options_.image_path, "--input_path", undistort_from,
                           "--output_path", out_, "--output_type", "COLMAP", "--max_image_size",
                           std::to_string(settings_.preset.max_image_size)},
                          log_path);
  } catch (const Error& e) {
    throw Error(FirstLine(e.what()));
  }
  record->results["registered"] = Join(registered, "\t");
  record->results["dropped"] = Join(dropped, "\t");
  record->results["detail"] =
      std::to_string(registered.size()) + " images of the given model undistorted" + triangulated_note;
  RestoreRegistration(*record);
}

void Pipeline::RestoreRegistration(const StageRecord& record) {
  summary_.registered_images = Split(record.results.at("registered"), '\t');
  summary_.dropped_images = Split(record.results.at("dropped"), '\t');
  if (!summary_.dropped_images.empty()) {
    Note("SfM could not register " + std::to_string(summary_.dropped_images.size()) + " image(s), left out: " +
         Join(summary_.dropped_images, ", ", 20));
  }
}

void Pipeline::RunAlignStage(StageRecord* record) {
  // Always from the model as the undistorter wrote it, kept aside (copied whole, then renamed) on first use, so
  // an interrupted alignment is redone from the original and never applied twice.
  const fs::path sparse = fs::path(out_) / "sparse", original = fs::path(out_) / ".mvs2" / "sparse_unaligned";
  if (options_.align_to.empty()) {
    if (fs::is_directory(original)) {
      const fs::path tmp = fs::path(out_) / ".mvs2" / "sparse_restoring";
      RemovePath(tmp);
      fs::copy(original, tmp, fs::copy_options::recursive);
      RemovePath(sparse);
      fs::rename(tmp, sparse);
      RemovePath(original);
    }
    record->results["detail"] = "the SfM frame";
    return;
  }
  if (!fs::is_directory(original)) {
    const fs::path tmp = fs::path(out_) / ".mvs2" / "sparse_unaligned.tmp";
    RemovePath(tmp);
    fs::copy(sparse, tmp, fs::copy_options::recursive);
    fs::rename(tmp, original);
  }
  colmap::Reconstruction model = colmap::ReadSparseModel(original.string());
  const colmap::Reconstruction reference = colmap::ReadSparseModel(options_.align_to);
  std::vector<Eigen::Vector3d> source, target;
  for (const colmap::Image& image : model.images) {
    const int r = reference.FindImageByName(image.name);
    if (r < 0) continue;
    source.push_back(image.pose.center());
    target.push_back(reference.images[r].pose.center());
  }
  MVS2_CHECK(source.size() >= 3, "--align_to " << options_.align_to << ": only " << source.size()
                                               << " of the model's images are in the reference model, at least 3 "
                                                  "are needed");
  const colmap::AlignmentResult alignment = colmap::AlignSimilarity(source, target);
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  for (const Eigen::Vector3d& x : target) centroid += x;
  centroid /= target.size();
  double extent = 0;
  for (const Eigen::Vector3d& x : target) extent = std::max(extent, (x - centroid).norm());
  MVS2_CHECK(alignment.rms_error <= 0.05 * extent,
             "--align_to " << options_.align_to << ": the camera centres do not fit a similarity (RMS error "
                           << alignment.rms_error << ", 5% of the reference cameras' extent is " << 0.05 * extent
                           << ")");
  const colmap::Similarity3& T = alignment.transform;
  for (colmap::Image& image : model.images) {
    image.pose = Pose::FromCenter(image.pose.R() * T.R.transpose(), T.Apply(image.pose.center()));
  }
  for (colmap::Point3D& point : model.points3D) point.xyz = T.Apply(point.xyz);
  colmap::WriteSparseModel(model, sparse.string(), colmap::ModelFormat::kBinary);
  std::ostringstream detail;
  detail << source.size() << " camera centres, scale " << std::setprecision(4) << T.scale << ", RMS error "
         << alignment.rms_error << " (" << std::setprecision(2) << 100.0 * alignment.rms_error / extent
         << "% of the extent)";
  record->results["detail"] = detail.str();
}

void Pipeline::RunDepthStage(StageRecord* record) {
  // The maps of an interrupted run are complete files (written atomically) and are reused when that run had
  // these options; any other maps are stale.
  const std::string started = (fs::path(out_) / ".mvs2" / "depth.started").string();
  StageRecord current;
  current.options = record->options;
  const std::optional<StageRecord> previous = ReadRecord(started);
  if (!previous || previous->options != current.options) {
    for (const char* dir : {"depth_maps", "normal_maps", "confidence_maps", "occlusion_maps"}) {
      RemovePath(fs::path(out_) / "stereo" / dir);
    }
    WriteRecord(started, current);
  }
  PatchMatchStereoOptions pms;
  pms.workspace_path = out_;
  pms.max_image_size = -1;  // the undistorter already applied it
  pms.geom_consistency = true;
  pms.num_depths = settings_.preset.num_depths;
  pms.num_views = settings_.preset.num_views;
  pms.weights = settings_.weights;
  pms.device = options_.device;
  pms.num_threads = options_.num_threads;
  pms.memory_budget_gb = options_.memory_budget_gb;
  pms.adapt_iters = options_.adapt_iters;
  pms.verbose = options_.verbose;
  const PatchMatchStereoSummary result = RunPatchMatchStereo(pms);
  for (const std::string& skipped : result.skipped) Note("no depth map for " + skipped);
  record->results["depth_maps"] = std::to_string(result.num_images);
  record->results["detail"] = std::to_string(result.num_images) + " depth maps" +
                              (result.num_resumed > 0 ? " (" + std::to_string(result.num_resumed) + " resumed)" : "");
  summary_.num_depth_maps = result.num_images;
}

void Pipeline::RunFusionStage(StageRecord* record) {
  StereoFusionOptions fusion;
  fusion.workspace_path = out_;
  fusion.output_path = (fs::path(out_) / "fused.ply").string();
  fusion.input_type = "geometric";
  fusion.fusion = settings_.preset.fusion;
  fusion.filters = settings_.preset.filters;
  const StereoFusionSummary result = RunStereoFusion(fusion);
  if (result.num_points == 0) Note("the fusion kept no points: the depth maps do not agree across views");
  record->results["points"] = std::to_string(result.num_points);
  record->results["detail"] = std::to_string(result.num_points) + " points from " + std::to_string(result.num_images) +
                              " depth maps";
  summary_.num_points = result.num_points;
}

void Pipeline::RunMeshStage(StageRecord* record) {
  const fs::path target = fs::path(out_) / "meshed-poisson.ply";
  RemovePath(target);
  if (summary_.num_points == 0) {
    Note("no mesh: the fused cloud is empty");
    record->results["detail"] = "skipped: no points";
    return;
  }
  // poisson_mesher writes in place, so it writes a temporary name that is renamed once complete.
  const std::string tmp = (fs::path(out_) / ".mvs2" / "meshed-poisson.tmp.ply").string();
  const std::string log_path = (fs::path(out_) / ".mvs2" / "logs" / "poisson_mesher.log").string();
  try {
    colmap::RunColmapStep(settings_.colmap, "poisson_mesher",
                          {"--log_to_stderr", "1", "--input_path", (fs::path(out_) / "fused.ply").string(),
                           "--output_path", tmp, "--PoissonMeshing.num_threads", "1"},
                          log_path);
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

PipelineSummary Pipeline::Run() {
  CheckOptions();
  const std::string fingerprint = FingerprintPhotos(&images_, &summary_.skipped_files);
  summary_.num_input_images = static_cast<int>(images_.size());
  PrepareOutput(fingerprint);
  const FolderLock lock(out_);
  if (!summary_.skipped_files.empty()) {
    Note("skipped " + std::to_string(summary_.skipped_files.size()) + " non-image file(s) in " + options_.image_path +
         ": " + Join(summary_.skipped_files, ", ", 20));
  }
  const QualityPreset& p = settings_.preset;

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
  auto view_pixels = [this]() {
    double w = max_width_, h = max_height_;
    const int max_size = settings_.preset.max_image_size;
    if (max_size > 0 && std::max(w, h) > max_size) {
      const double s = max_size / std::max(w, h);
      w *= s;
      h *= s;
    }
    return w * h;
  };
  auto needed = [this](double estimate_gb) {
    return options_.min_free_space_gb ? *options_.min_free_space_gb : estimate_gb;
  };
  if (options_.sparse_path.empty()) {
    stages.push_back({"sfm", "structure from motion and undistortion (colmap)",
                      {{"camera_model", options_.camera_model},
                       {"single_camera", std::to_string(options_.single_camera)},
                       {"matcher", options_.matcher},
                       {"max_image_size", std::to_string(p.max_image_size)}},
                      [this](StageRecord* r) { RunSfmStage(r); },
                      [this](const StageRecord& r) { RestoreRegistration(r); },
                      [this, needed]() { return needed(2.0 * image_bytes_ / kGb + 0.2); }});
  } else {
    const std::string model = colmap::ResolveSparseModelPath(options_.sparse_path);
    stages.push_back({"undistort", "undistortion of the given model (colmap)",
                      {{"sparse", fs::absolute(model).string()},
                       {"model_hash", ModelHash(model)},
                       {"max_image_size", std::to_string(p.max_image_size)}},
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
                     {"num_views", std::to_string(p.num_views)},
                     {"device", options_.device},
                     {"adapt_iters", std::to_string(options_.adapt_iters)}},
                    [this](StageRecord* r) { RunDepthStage(r); },
                    [this](const StageRecord& r) { summary_.num_depth_maps = std::atoi(r.results.at("depth_maps").c_str()); },
                    [this, needed, view_pixels]() {
                      return needed(summary_.registered_images.size() * view_pixels() * 40.0 / kGb + 0.1);
                    }});
  stages.push_back({"fusion", "fusion into fused.ply",
                    {{"min_num_pixels", std::to_string(p.fusion.min_num_pixels)},
                     {"max_reproj_error", FormatDouble(p.fusion.max_reproj_error)},
                     {"max_depth_error", FormatDouble(p.fusion.max_depth_error)},
                     {"max_normal_error", FormatDouble(p.fusion.max_normal_error)},
                     {"min_confidence", FormatDouble(p.fusion.min_confidence)},
                     {"sor_neighbors", std::to_string(p.filters.sor_neighbors)},
                     {"sor_std_ratio", FormatDouble(p.filters.sor_std_ratio)},
                     {"voxel_size", FormatDouble(p.filters.voxel_size)}},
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
                    {{"mesh", std::to_string(options_.mesh)}},
                    [this](StageRecord* r) { RunReportStage(r); },
                    [this](const StageRecord&) { summary_.report_path = (fs::path(out_) / "report.html").string(); },
                    nullptr});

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
      for (auto it = first; it != std::end(kAllStages); ++it) RemovePath(RecordPath(out_, *it));
      upstream_ran = true;
      if (stage.space_gb) {
        const double need = stage.space_gb(), free = FreeSpaceGb(out_);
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

}  // namespace

PipelineSummary RunPipeline(const PipelineOptions& options) {
  Pipeline pipeline(options);
  return pipeline.Run();
}

std::string FormatPipelineSummary(const PipelineSummary& summary) {
  std::ostringstream out;
  out << std::fixed << std::setprecision(2);
  out << "Summary:\n";
  out << "  images:     " << summary.num_input_images << " found, " << summary.registered_images.size()
      << " registered";
  if (!summary.dropped_images.empty()) out << " (not registered: " << Join(summary.dropped_images, ", ", 10) << ")";
  out << "\n";
  if (!summary.skipped_files.empty()) {
    out << "  skipped:    " << summary.skipped_files.size() << " non-image file(s): "
        << Join(summary.skipped_files, ", ", 10) << "\n";
  }
  out << "  depth maps: " << summary.num_depth_maps << "\n";
  out << "  points:     " << summary.num_points;
  if (!summary.fused_path.empty()) out << " (" << summary.fused_path << " + .vis)";
  out << "\n";
  if (!summary.mesh_path.empty()) out << "  mesh:       " << summary.mesh_path << "\n";
  if (!summary.report_path.empty()) out << "  report:     " << summary.report_path << "\n";
  out << "  stages:\n";
  for (const StageResult& stage : summary.stages) {
    out << "    " << std::left << std::setw(10) << stage.name << std::setw(8) << (stage.ran ? "ran" : "skipped")
        << std::right << std::setw(12) << Progress::FormatDuration(stage.seconds) << "  " << stage.detail << "\n";
  }
  out << "  total:      " << Progress::FormatDuration(summary.seconds) << ", peak memory " << summary.peak_memory_gb
      << " GB (mvs2-pipeline), " << summary.peak_child_memory_gb << " GB (largest colmap step)\n";
  return out.str();
}

}  // namespace mvs2
