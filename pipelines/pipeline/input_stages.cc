// The stages that make the model: check (the photos), sfm or undistort (colmap), align (--align_to).
#include <algorithm>
#include <cctype>
#include <filesystem>
#include <iomanip>
#include <map>
#include <set>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "colmap_plugin/alignment.h"
#include "colmap_plugin/colmap_runner.h"
#include "colmap_plugin/dense_io.h"
#include "colmap_plugin/image_codecs.h"
#include "colmap_plugin/sparse_model.h"
#include "core/error.h"
#include "core/file_io.h"
#include "core/progress.h"
#include "core/strings.h"
#include "pipelines/pipeline/runner.h"

namespace fs = std::filesystem;

namespace mvs2 {
namespace pipeline {

namespace {

struct ImageInfo {
  std::string name;
  int width = 0;
  int height = 0;
};

}  // namespace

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
    if (ext == ".jpg" || ext == ".jpeg") ok = colmap::JpegIsComplete(bytes, &why);
    else if (ext == ".png") ok = colmap::PngIsComplete(bytes, &why);
    if (ok) {
      // The header's size against what the file can hold, before OpenCV allocates for it.
      try {
        colmap::ProbeImage(path, bytes);
      } catch (const Error& e) {
        ok = false;
        const std::string message = FirstLine(e.what());
        const size_t at = message.find(path + ": ");
        why = at == std::string::npos ? message : message.substr(at + path.size() + 2);
      }
    }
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
  MVS2_CHECK(problems.empty(), problems.size() << " unreadable image(s): " << JoinStrings(problems, "; ", 5)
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
    MVS2_THROW(dir << ": the images have " << by_size.size() << " different sizes: " << JoinStrings(sizes, ", ", 4)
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
         " (" + JoinStrings(large, ", ", 3) + "): the undistorter downscales them to " + std::to_string(max_size) +
         " pixels on the longest side, which bounds the network's memory");
  }
  record->results["images"] = JoinStrings(images_, "\t");
  record->results["skipped_files"] = JoinStrings(summary_.skipped_files, "\t");
  record->results["notes"] =
      JoinStrings(std::vector<std::string>(summary_.notes.begin() + first_note, summary_.notes.end()), "\t");
  record->results["max_width"] = std::to_string(max_width_);
  record->results["max_height"] = std::to_string(max_height_);
  record->results["image_bytes"] = FormatExact(image_bytes_);
  record->results["detail"] = std::to_string(images_.size()) + " images, up to " + std::to_string(max_width_) + "x" +
                              std::to_string(max_height_);
}

void Pipeline::RestoreCheck(const StageRecord& record) {
  max_width_ = std::atoi(record.results.at("max_width").c_str());
  max_height_ = std::atoi(record.results.at("max_height").c_str());
  image_bytes_ = std::atof(record.results.at("image_bytes").c_str());
  for (const std::string& note : SplitString(record.results.at("notes"), '\t')) Note(note);
}

colmap::SfmOptions Pipeline::SfmSettings() {
  colmap::SfmOptions sfm;
  sfm.colmap_binary = settings_.colmap;
  sfm.camera_model = options_.camera_model;
  sfm.single_camera = options_.single_camera;
  sfm.matcher = options_.matcher;
  sfm.exhaustive_max_images = options_.exhaustive_max_images;
  sfm.vocab_tree_path = options_.vocab_tree_path;
  // Kept across reruns (the sfm stage clears OUT/sfm): a resumed or repeated SfM of the same photos reuses it.
  sfm.vocab_tree_cache_dir = (fs::path(out_) / ".mvs2" / "vocab_tree").string();
  sfm.images_fingerprint = photos_fingerprint_;
  sfm.max_image_size = settings_.preset.max_image_size;
  sfm.num_threads = options_.num_threads;
  if (!options_.mask_path.empty()) {
    // Features in masked-out pixels are not extracted (COLMAP's own convention: MASK_PATH/NAME.png).
    sfm.extra_args["feature_extractor"] = {"--ImageReader.mask_path", fs::absolute(options_.mask_path).string()};
  }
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
                                                      << " (" << JoinStrings(images_, ", ", 8)
                                                      << "): they share too few features (log: " << out_
                                                      << "/sfm/logs)");
    }
    throw Error(FirstLine(message));
  }
  log() << colmap::FormatSfmResult(result);
  const int registered = static_cast<int>(result.registered_images.size());
  MVS2_CHECK(registered >= options_.min_registered_images,
             "SfM registered only " << registered << " of " << result.input_images.size() << " images ("
                                    << JoinStrings(result.registered_images, ", ", 8)
                                    << "); could not register: " << JoinStrings(result.dropped_images, ", ", 20)
                                    << "; at least " << options_.min_registered_images << " are needed");
  record->results["registered"] = JoinStrings(result.registered_images, "\t");
  record->results["dropped"] = JoinStrings(result.dropped_images, "\t");
  record->results["detail"] = std::to_string(registered) + " of " + std::to_string(result.input_images.size()) +
                              " images registered, " + result.matcher.matcher + " matcher (" +
                              result.matcher.reason + "), " + std::to_string(result.num_matched_pairs) + " pairs";
  UndistortMasks(result.model_path, record);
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
                                         << options_.image_path << ": " << JoinStrings(missing, ", ", 8));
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
  record->results["registered"] = JoinStrings(registered, "\t");
  record->results["dropped"] = JoinStrings(dropped, "\t");
  record->results["detail"] =
      std::to_string(registered.size()) + " images of the given model undistorted" + triangulated_note;
  UndistortMasks(undistort_from, record);
  RestoreRegistration(*record);
}

void Pipeline::UndistortMasks(const std::string& model_path, StageRecord* record) {
  if (options_.mask_path.empty()) return;
  // colmap image_undistorter maps the masks exactly as it mapped the photos (any camera model, the same
  // max_image_size) when it reads them as the images of a copy of the model renamed NAME -> NAME.png, which is
  // where COLMAP's masks are. Photos without a mask get a blank (all-kept) one of their size.
  colmap::Reconstruction model = colmap::ReadSparseModel(model_path);
  const fs::path work = fs::path(out_) / ".mvs2" / "masks";
  RemoveAll(work);
  const fs::path input = work / "input", renamed = work / "model", undistorted = work / "undistorted";
  std::vector<std::string> missing;
  Progress progress("reading masks", model.images.size());
  for (colmap::Image& image : model.images) {
    const fs::path mask = fs::path(options_.mask_path) / (image.name + ".png");
    const Camera& camera = model.cameras.at(image.camera_id);
    const fs::path copy = input / (image.name + ".png");
    CreateDirectories(copy.parent_path().string());
    if (fs::is_regular_file(mask)) {
      const Mask m = colmap::ReadMask(mask.string());
      MVS2_CHECK(m.width() == camera.width() && m.height() == camera.height(),
                 mask.string() << ": the mask is " << m.width() << "x" << m.height() << ", but the photo "
                               << image.name << " is " << camera.width() << "x" << camera.height());
      fs::copy_file(mask, copy);
    } else {
      missing.push_back(image.name);
      Mask blank;
      blank.Resize(camera.width(), camera.height(), 255);
      colmap::WriteMask(copy.string(), blank);
    }
    image.name += ".png";
    progress.Step(image.name);
  }
  progress.Finish();
  CreateDirectories(renamed.string());
  colmap::WriteSparseModel(model, renamed.string(), colmap::ModelFormat::kBinary);
  const std::string log_path = (fs::path(out_) / ".mvs2" / "logs" / "mask_undistorter.log").string();
  try {
    colmap::RunColmapStep(settings_.colmap, "image_undistorter",
                          {"--log_to_stderr", "1", "--image_path", input.string(), "--input_path", renamed.string(),
                           "--output_path", undistorted.string(), "--output_type", "COLMAP", "--max_image_size",
                           std::to_string(settings_.preset.max_image_size)},
                          log_path);
  } catch (const Error& e) {
    throw Error("undistorting the masks: " + FirstLine(e.what()));
  }
  // Interpolation blurs the edges: a pixel is kept where at least half of it was.
  const fs::path target = MasksDir();
  RemoveAll(target);
  for (const colmap::Image& image : model.images) {
    const std::string name = image.name.substr(0, image.name.size() - 4);
    const fs::path from = undistorted / "images" / image.name;
    MVS2_CHECK(fs::is_regular_file(from), "colmap image_undistorter wrote no undistorted mask for " << name
                                                                                              << " (log: " << log_path << ")");
    Mask mask = colmap::ReadMask(from.string());
    for (uint8_t& v : mask.data()) v = v >= 128 ? 255 : 0;
    const fs::path to = target / (name + ".png");
    CreateDirectories(to.parent_path().string());
    colmap::WriteMask(to.string(), mask);
  }
  RemoveAll(work);
  if (!missing.empty()) {
    Note(std::to_string(missing.size()) + " of " + std::to_string(model.images.size()) + " photos have no mask in " +
         options_.mask_path + " and are used whole: " + JoinStrings(missing, ", ", 8));
  }
  record->results["masks"] = std::to_string(model.images.size() - missing.size());
  record->results["masks_missing"] = JoinStrings(missing, "\t");
  record->results["detail"] += ", " + std::to_string(model.images.size() - missing.size()) + " masks";
}

void Pipeline::RestoreRegistration(const StageRecord& record) {
  summary_.registered_images = SplitString(record.results.at("registered"), '\t');
  summary_.dropped_images = SplitString(record.results.at("dropped"), '\t');
  const auto masks = record.results.find("masks");
  summary_.num_masks = masks == record.results.end() ? 0 : std::atoi(masks->second.c_str());
  if (!summary_.dropped_images.empty()) {
    Note("SfM could not register " + std::to_string(summary_.dropped_images.size()) + " image(s), left out: " +
         JoinStrings(summary_.dropped_images, ", ", 20));
  }
}

void Pipeline::RunAlignStage(StageRecord* record) {
  // Always from the model as the undistorter wrote it, kept aside (copied whole, then renamed) on first use, so
  // an interrupted alignment is redone from the original and never applied twice.
  const fs::path sparse = fs::path(out_) / "sparse", original = fs::path(out_) / ".mvs2" / "sparse_unaligned";
  if (options_.align_to.empty()) {
    if (fs::is_directory(original)) {
      const fs::path tmp = fs::path(out_) / ".mvs2" / "sparse_restoring";
      RemoveAll(tmp);
      fs::copy(original, tmp, fs::copy_options::recursive);
      RemoveAll(sparse);
      fs::rename(tmp, sparse);
      RemoveAll(original);
    }
    record->results["detail"] = "the SfM frame";
    return;
  }
  if (!fs::is_directory(original)) {
    const fs::path tmp = fs::path(out_) / ".mvs2" / "sparse_unaligned.tmp";
    RemoveAll(tmp);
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
}  // namespace pipeline
}  // namespace mvs2
