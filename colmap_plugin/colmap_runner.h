// Driving the `colmap` binary: a subprocess runner that logs to a file and reports failures with the log's tail,
// and the structure-from-motion driver (features, matching, mapper, undistortion) that turns a folder of photos
// into a COLMAP dense workspace.
#pragma once

#include <map>
#include <string>
#include <vector>

#include "core/progress.h"

namespace mvs2 {
namespace colmap {

// The full path of `program` (a bare name is searched on PATH; a name with '/' is checked as is). Throws with
// installation advice when it is not found or not executable.
std::string FindColmapBinary(const std::string& program = "colmap");

struct ColmapRunResult {
  int exit_code = -1;
  double seconds = 0.0;
};

// Runs `binary args...` with stdout and stderr appended to `log_path` (created with its folder), and
// QT_QPA_PLATFORM=offscreen unless the environment sets it, in `working_dir` when given (where a program that
// writes temporaries into its current folder, like poisson_mesher's PR_XXXXXX files, leaves them; the paths in
// `args` must then be absolute). Does not throw on a non-zero exit; see RunColmapStep for that.
ColmapRunResult RunLogged(const std::string& binary, const std::vector<std::string>& args, const std::string& log_path,
                          const std::string& working_dir = "");

// The last `num_lines` lines of a file (empty when it cannot be read).
std::string TailOfFile(const std::string& path, int num_lines);

// Runs one colmap subcommand (`colmap STEP args...`), logging to `log_path`; throws when it exits non-zero,
// naming the step, the exit code, the log file and its last lines.
ColmapRunResult RunColmapStep(const std::string& binary, const std::string& step, const std::vector<std::string>& args,
                              const std::string& log_path, const std::string& working_dir = "");

struct SfmOptions {
  // The colmap executable: a name searched on PATH or a path.
  std::string colmap_binary = "colmap";
  // COLMAP's camera model for the unknown intrinsics. SIMPLE_RADIAL (COLMAP's default) suits most photo sets;
  // PINHOLE or OPENCV when the lens is known to be distortion-free or strongly distorted.
  std::string camera_model = "SIMPLE_RADIAL";
  // One camera shared by all images (photos from one camera with fixed zoom, the usual case for a small set):
  // pooling every image's constraints on the intrinsics is what registers all 16 templeSparseRing views.
  bool single_camera = true;
  // "auto": exhaustive up to exhaustive_max_images images, sequential above; "exhaustive": every pair
  // (best for small unordered sets); "sequential": each image with its `sequential_overlap` successors in file
  // name order (video-like, ordered sets).
  std::string matcher = "auto";
  int exhaustive_max_images = 150;
  int sequential_overlap = 10;
  // SIFT features per image (COLMAP's default).
  int max_num_features = 8192;
  // Mapper registration thresholds, relaxed from COLMAP's defaults (30, 0.25, 100): small sets of a few dozen
  // images have fewer matches per pair, and the defaults leave views unregistered (13 of 16 on
  // templeSparseRing, 16 of 16 with these values). Large sets hardly notice the difference.
  int abs_pose_min_num_inliers = 15;
  double abs_pose_min_inlier_ratio = 0.15;
  int init_min_num_inliers = 50;
  // Let bundle adjustment refine the shared camera's principal point. Off, as in COLMAP: it is weakly
  // observable. On templeSparseRing (exact principal point (302.3, 246.9), no distortion) refining usually
  // recovers it, (310, 247), but in one of three runs under load it wandered to (202, 259) with an invented
  // radial distortion of -0.31, which would ruin the undistorted images; held at the centre, the model absorbs
  // the offset in a smaller bogus distortion and the camera centres stay within 1% of the ring (up to 0.8%).
  // Turn it on for photo sets known to be cropped off centre.
  bool refine_principal_point = false;
  // image_undistorter: the longest side of the undistorted images (and so of every depth map), -1 = keep. 1600
  // keeps memory of the network's cost volumes bounded on photos from modern cameras.
  int max_image_size = 1600;
  // Threads for colmap's steps; -1 = all cores.
  int num_threads = -1;
  // Extra arguments per step, e.g. {"mapper", {"--Mapper.ba_refine_principal_point", "1"}}.
  std::map<std::string, std::vector<std::string>> extra_args;
  // Where the [i/N] step lines go.
  ProgressOptions progress;

  // Throws naming the bad field and its value.
  void Check() const;
};

struct SfmStepTiming {
  std::string step;  // "feature_extractor", ...
  double seconds = 0.0;
};

struct SfmResult {
  std::string workspace_path;            // the dense workspace: images/, sparse/, stereo/
  std::string model_path;                // the mapper's model that was kept (WORKSPACE/sfm/sparse/N)
  int num_models = 0;                    // models the mapper produced
  std::vector<std::string> input_images;       // images found in the input folder
  std::vector<std::string> registered_images;  // in the kept model, sorted
  std::vector<std::string> dropped_images;     // input images not in the kept model, sorted
  std::vector<SfmStepTiming> timings;
  std::string log_dir;                   // WORKSPACE/sfm/logs, one log per step
};

// Runs feature extraction, matching, the mapper and image_undistorter on the photos in `image_path`. Everything
// goes under `workspace_path`: sfm/database.db, sfm/sparse/N (the mapper's models), sfm/logs/NN_step.log, and
// the dense workspace itself (images/, sparse/, stereo/) made from the model with the most registered images.
// Throws when a step fails or the mapper registers nothing.
SfmResult RunSfm(const std::string& image_path, const std::string& workspace_path, const SfmOptions& options);

// The images table of a COLMAP database (database.db): id, name and camera of every image, by id.
struct DatabaseImage {
  uint32_t image_id = 0;
  std::string name;
  uint32_t camera_id = 0;
};
std::vector<DatabaseImage> ReadDatabaseImages(const std::string& database_path);

// A model with known cameras and poses but no 3D points (poses from a rig, a robot, a benchmark's exact
// cameras) gets its points as in COLMAP's FAQ "reconstruct sparse model from known camera poses": features and
// matches of its images into work_dir/database.db, then `colmap point_triangulator` with the poses and
// intrinsics held. COLMAP pairs the model's images with the database's by id (and checks the names), so the
// model is first rewritten into work_dir/known/ with the database's image and camera ids (feature_extractor,
// one camera per image, numbers images in the order its threads finish them). The result,
// the given poses with triangulated points, is written to work_dir/triangulated/ and its path returned; logs go
// to work_dir/logs/. Throws when a step fails or no point is triangulated. Only image_path, colmap_binary,
// matcher, exhaustive_max_images, sequential_overlap, max_num_features and num_threads of `options` are used.
std::string TriangulateKnownPoses(const std::string& image_path, const std::string& model_path,
                                  const std::string& work_dir, const SfmOptions& options);

// One line per fact: models, registered and dropped images, time per step.
std::string FormatSfmResult(const SfmResult& result);

}  // namespace colmap
}  // namespace mvs2
