// Driving the `colmap` binary: a subprocess runner that logs to a file and reports failures with the log's tail,
// and the structure-from-motion driver (features, matching, mapper, undistortion) that turns a folder of photos
// into a COLMAP dense workspace.
#pragma once

#include <map>
#include <string>
#include <vector>

#include "colmap_plugin/exif_gps.h"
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
  // Which image pairs are matched (docs/PIPELINE.md, "Matching"):
  //   "exhaustive"  every pair, n(n-1)/2: best for small unordered sets, quadratic in time.
  //   "sequential"  each image with its `sequential_overlap` successors in file-name order (video frames,
  //                 photos taken along a path); no loop closure when asked for by name (auto's has it).
  //   "vocab_tree"  each image with the `vocab_tree_num_images` images most similar to it by a vocabulary tree
  //                 of SIFT words (colmap vocab_tree_matcher): at most n * vocab_tree_num_images pairs. The tree
  //                 is `vocab_tree_path` when given, else built from this scene's own features (colmap
  //                 vocab_tree_builder) and kept in `vocab_tree_cache_dir`, reused while the photos are the same.
  //   "spatial"     each image with its `spatial_max_num_neighbors` nearest images by the GPS position in its
  //                 EXIF, up to `spatial_max_distance` metres (colmap spatial_matcher); images without GPS get
  //                 no pairs.
  //   "auto"        exhaustive up to exhaustive_max_images images; above, spatial when every image has a GPS
  //                 position and they span at least kAutoSpatialMinSpreadMetres; else, when the names are one
  //                 numbered sequence, a probe (a few consecutive and far-apart pairs matched with colmap
  //                 matches_importer) decides: sequential with loop detection through the tree when consecutive
  //                 pairs match and far ones do not (video frames), else vocab_tree. File names alone do not tell
  //                 video frames from a camera's numbered photos of an unordered set.
  std::string matcher = "auto";
  // 150 images: exhaustive's n(n-1)/2 = 11,175 pairs are about what the vocabulary tree matches at its default
  // 50 neighbours (up to 7,500 pairs, plus building the tree); the crossing is near 2 * vocab_tree_num_images.
  int exhaustive_max_images = 150;
  int sequential_overlap = 10;
  // Nearest images by the tree matched per image (VocabTreeMatching.num_images).
  int vocab_tree_num_images = 50;
  // A tree file in colmap's format to use instead of building one (e.g. one of COLMAP's published trees).
  std::string vocab_tree_path;
  // Where the tree built from the scene's features is kept as vocab_tree_KEY.bin (KEY: the photos' content, the
  // feature count and the tree's size); empty = WORKSPACE/.mvs2/vocab_tree. Written atomically.
  std::string vocab_tree_cache_dir;
  // The photos' content fingerprint when the caller already has one (the pipeline's); empty = hashed here.
  std::string images_fingerprint;
  // Spatial matcher: neighbours per image and their farthest distance in metres (COLMAP's defaults).
  int spatial_max_num_neighbors = 50;
  double spatial_max_distance = 100.0;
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

// "auto" picks spatial only when the GPS positions span at least this many metres: below it, consumer GPS
// error (about 5 m) is as large as the distances between photos and says nothing about which ones overlap.
constexpr double kAutoSpatialMinSpreadMetres = 20.0;

// The matcher that runs for `num_images` images with `num_with_gps` GPS positions spanning `gps_spread_m`
// metres, and why, in one line (the "auto" rule above; an explicit choice is returned as it is). Throws when
// "spatial" is asked for and no image has GPS.
struct MatcherChoice {
  std::string matcher;  // exhaustive, sequential, vocab_tree or spatial
  std::string reason;
};
MatcherChoice ChooseMatcher(const SfmOptions& options, size_t num_images, size_t num_with_gps, double gps_spread_m);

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
  MatcherChoice matcher;                 // what matched the images, and why
  std::string vocab_tree_path;           // the tree vocab_tree used (empty for the other matchers)
  std::string vocab_tree_origin;         // "built" in this run, "reused" from the cache, or "given"
  size_t num_images_with_gps = 0;        // images whose EXIF had a GPS position
  size_t num_matched_pairs = 0;          // image pairs the matcher matched (rows of the database's matches)
  size_t num_verified_pairs = 0;         // of those, pairs with a verified two-view geometry
};

// Runs feature extraction, matching, the mapper and image_undistorter on the photos in `image_path`. Everything
// goes under `workspace_path`: sfm/database.db, sfm/sparse/N (the mapper's models), sfm/logs/NN_step.log, and
// the dense workspace itself (images/, sparse/, stereo/) made from the model with the most registered images.
// Throws when a step fails or the mapper registers nothing.
SfmResult RunSfm(const std::string& image_path, const std::string& workspace_path, const SfmOptions& options);

// The images table of a COLMAP database (database.db): id, name, camera and GPS position of every image, by id.
struct DatabaseImage {
  uint32_t image_id = 0;
  std::string name;
  uint32_t camera_id = 0;
  // The position prior feature_extractor read from the EXIF (latitude, longitude, altitude); colmap stores NaN,
  // which SQLite keeps as NULL, for photos without GPS.
  bool has_gps = false;
  GpsPosition gps;
};
std::vector<DatabaseImage> ReadDatabaseImages(const std::string& database_path);

// Image pairs in a database: rows of the matches table (pairs the matcher compared) and of two_view_geometries
// with at least one inlier (pairs it verified).
struct DatabasePairCounts {
  size_t matched = 0;
  size_t verified = 0;
};
DatabasePairCounts CountDatabasePairs(const std::string& database_path);

// A model with known cameras and poses but no 3D points (poses from a rig, a robot, a benchmark's exact
// cameras) gets its points as in COLMAP's FAQ "reconstruct sparse model from known camera poses": features and
// matches of its images into work_dir/database.db, then `colmap point_triangulator` with the poses and
// intrinsics held. COLMAP pairs the model's images with the database's by id (and checks the names), so the
// model is first rewritten into work_dir/known/ with the database's image and camera ids (feature_extractor,
// one camera per image, numbers images in the order its threads finish them). The result,
// the given poses with triangulated points, is written to work_dir/triangulated/ and its path returned; logs go
// to work_dir/logs/. Throws when a step fails or no point is triangulated. The matcher is chosen as RunSfm
// chooses it (a vocabulary tree is kept in options.vocab_tree_cache_dir, or work_dir/../vocab_tree); of the
// rest of `options` only colmap_binary, max_num_features and num_threads are used.
std::string TriangulateKnownPoses(const std::string& image_path, const std::string& model_path,
                                  const std::string& work_dir, const SfmOptions& options);

// One line per fact: models, registered and dropped images, time per step.
std::string FormatSfmResult(const SfmResult& result);

}  // namespace colmap
}  // namespace mvs2
