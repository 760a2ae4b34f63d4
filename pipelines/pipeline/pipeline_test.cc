// mvs2-pipeline end to end, run as the real binary on tiny synthetic scenes: the stages, resuming, option
// changes, interrupted runs, and every kind of bad input. Most tests start from the scene's exact sparse model
// (--sparse) so they do not depend on SfM at tiny sizes; one runs the real SfM. The network is a small
// untrained model saved by the test: these tests check the plumbing, network/ and the training tests check
// the depth quality.
#include <algorithm>
#include <filesystem>
#include <fstream>
#include <random>
#include <regex>
#include <sstream>

#include <Eigen/Geometry>

#include <gtest/gtest.h>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "colmap_plugin/dense_io.h"
#include "colmap_plugin/sparse_model.h"
#include "colmap_plugin/testing.h"
#include "core/file_io.h"
#include "pipelines/pipeline/pipeline.h"
#include "pipelines/pipeline/testing.h"
#include "pipelines/synth/render.h"
#include "pipelines/synth/writer.h"
#include "tests/test_util.h"

namespace fs = std::filesystem;

namespace mvs2 {
namespace {


std::string Quote(const std::string& s) { return "'" + s + "'"; }

void CopyFolder(const std::string& from, const std::string& to) {
  fs::create_directories(to);
  fs::copy(from, to, fs::copy_options::recursive | fs::copy_options::overwrite_existing);
}

int CountFiles(const std::string& dir, const std::string& suffix) {
  if (!fs::is_directory(dir)) return 0;
  int count = 0;
  for (const auto& entry : fs::directory_iterator(dir)) {
    const std::string name = entry.path().filename().string();
    count += name.size() >= suffix.size() && name.compare(name.size() - suffix.size(), suffix.size(), suffix) == 0;
  }
  return count;
}

// A random-noise PNG: SIFT finds features on it, but none that match another image.
void WriteNoiseImage(const std::string& path, int width, int height, int seed) {
  cv::Mat noise(height, width, CV_8UC3);
  cv::RNG rng(seed);
  rng.fill(noise, cv::RNG::UNIFORM, 0, 256);
  ASSERT_TRUE(cv::imwrite(path, noise));
}

class PipelineTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new test::TempDir();
    pipeline::testing::WriteSmallScene(*dir_ / "scene");
    pipeline::testing::WriteTinyCheckpoint(*dir_ / "tiny.ckpt");
  }

  // One uninterrupted run that other runs with the same options must reproduce byte for byte; made on first
  // use (CTest runs every test in a process of its own).
  static std::string Reference() {
    const std::string reference = *dir_ / "reference";
    if (!fs::exists(reference + "/.mvs2/report.done")) {
      const test::CommandResult result = FromSparse(Scene("images"), reference);
      EXPECT_EQ(result.exit_code, 0) << result.output;
    }
    return reference;
  }
  static void TearDownTestSuite() { delete dir_; }

  static std::string Scene(const std::string& sub) { return *dir_ / ("scene/" + sub); }

  // A 12-view ring scene of the tests that need real SIFT matches (the suite's 6 views are too far apart).
  static void WriteRingScene(const std::string& dir, int width, int height, int supersample) {
    synth::SynthOptions options;
    options.num_views = 12;
    options.width = width;
    options.height = height;
    options.supersample = supersample;
    options.num_gt_points = 1000;
    options.occlusion_neighbors = 0;
    options.num_threads = 2;
    options.verbose = false;
    synth::WriteSynthScene(synth::RenderScene(options), dir);
  }

  // mvs2-pipeline IMAGES OUT with the tiny network, 2 threads, and `extra`.
  static test::CommandResult Pipeline(const std::string& images, const std::string& out, const std::string& extra,
                                      const std::string& env = "", const std::string& weights = "tiny") {
    const std::string weights_flag =
        weights == "tiny" ? " --weights " + Quote(*dir_ / "tiny.ckpt") : weights.empty() ? "" : " --weights " + weights;
    const std::string command = env + " " + Quote(test::BuildPath("pipelines/mvs2-pipeline")) + " " + Quote(images) +
                                " " + Quote(out) + weights_flag + " --num_depths 16 --threads 2 " + extra;
    return test::RunCommand(command);
  }
  static test::CommandResult FromSparse(const std::string& images, const std::string& out,
                                        const std::string& extra = "") {
    return Pipeline(images, out, "--sparse " + Quote(Scene("sparse")) + " " + extra);
  }

  // FromSparse with the shipped weights (models/mvs2_default.pt) and two agreeing views, for the tests that
  // need a cloud to look at: the tiny untrained network fuses only a handful of points.
  static test::CommandResult FromSparseTrained(const std::string& out, const std::string& extra) {
    return Pipeline(Scene("images"), out, "--sparse " + Quote(Scene("sparse")) + " --min_num_pixels 2 " + extra, "",
                    "");
  }

  // A failed run: non-zero exit and exactly one error line, the last one, containing `what`.
  static void ExpectOneLineError(const test::CommandResult& result, const std::string& what) {
    EXPECT_NE(result.exit_code, 0) << result.output;
    std::string output = result.output;
    while (!output.empty() && output.back() == '\n') output.pop_back();
    const std::string last = output.substr(output.rfind('\n') == std::string::npos ? 0 : output.rfind('\n') + 1);
    EXPECT_EQ(last.rfind("error: mvs2-pipeline: ", 0), 0u) << result.output;
    EXPECT_NE(last.find(what), std::string::npos) << "expected '" << what << "' in: " << last;
    size_t errors = 0;
    for (size_t pos = output.find("error:"); pos != std::string::npos; pos = output.find("error:", pos + 1)) ++errors;
    EXPECT_EQ(errors, 1u) << result.output;
  }

  static std::string ReadBytes(const std::string& path) { return ReadFile(path); }

  static test::TempDir* dir_;
};
test::TempDir* PipelineTest::dir_ = nullptr;

TEST_F(PipelineTest, RunsEveryStageFromASparseModelAndResumes) {
  test::TempDir tmp;
  const std::string out = tmp / "out";
  const test::CommandResult first = FromSparse(Scene("images"), out);
  ASSERT_EQ(first.exit_code, 0) << first.output;
  for (const char* file : {"fused.ply", "fused.ply.vis", "report.html", "sparse/cameras.bin", "images/0001.png",
                           "stereo/fusion.cfg"}) {
    EXPECT_TRUE(fs::is_regular_file(fs::path(out) / file)) << file;
  }
  EXPECT_EQ(CountFiles(out + "/stereo/depth_maps", ".geometric.bin"), 6);
  EXPECT_EQ(CountFiles(out + "/stereo/confidence_maps", ".bin"), 6);
  EXPECT_EQ(CountFiles(out + "/stereo/occlusion_maps", ".bin"), 6);
  const DepthMap depth = colmap::ReadDepthMap(colmap::MapPath(out, "0001.png", colmap::MapKind::kDepth));
  EXPECT_EQ(depth.width(), 160);
  EXPECT_EQ(depth.height(), 120);
  for (const char* stage : {"check", "undistort", "depth", "fusion", "report"}) {
    EXPECT_TRUE(fs::is_regular_file(out + "/.mvs2/" + stage + ".done")) << stage;
  }
  EXPECT_NE(first.output.find("6 found, 6 registered"), std::string::npos) << first.output;
  EXPECT_NE(first.output.find("depth maps: 6"), std::string::npos) << first.output;
  EXPECT_NE(first.output.find("peak memory"), std::string::npos) << first.output;
  const std::string report = ReadBytes(out + "/report.html");
  EXPECT_NE(report.find("data:image/png;base64,"), std::string::npos);
  // Deterministic for a given thread count: the suite's reference run in another folder gave the same cloud.
  const std::string fused = ReadBytes(out + "/fused.ply");
  EXPECT_EQ(fused, ReadBytes(Reference() + "/fused.ply"));

  // Same command: every stage is skipped and nothing is rewritten. Another --matcher too: the model has its
  // points, so no matching happens and the undistortion's record leaves the matcher out.
  const auto fused_time = fs::last_write_time(out + "/fused.ply");
  const test::CommandResult again = FromSparse(Scene("images"), out, "--matcher sequential");
  ASSERT_EQ(again.exit_code, 0) << again.output;
  for (const char* stage : {"check", "undistort", "depth", "fusion", "report"}) {
    EXPECT_TRUE(std::regex_search(again.output, std::regex(std::string("\\] ") + stage + ": done before, skipped")))
        << stage << "\n" << again.output;
  }
  EXPECT_EQ(fs::last_write_time(out + "/fused.ply"), fused_time);
  EXPECT_NE(again.output.find("depth maps: 6"), std::string::npos) << again.output;

  // A fusion option changed: check, undistortion and depth are kept, fusion and report run again.
  const test::CommandResult fusion_changed = FromSparse(Scene("images"), out, "--min_num_pixels 2");
  ASSERT_EQ(fusion_changed.exit_code, 0) << fusion_changed.output;
  EXPECT_NE(fusion_changed.output.find("depth: done before, skipped"), std::string::npos) << fusion_changed.output;
  EXPECT_NE(fusion_changed.output.find("fusion: done in"), std::string::npos) << fusion_changed.output;
  EXPECT_NE(fusion_changed.output.find("report: done in"), std::string::npos) << fusion_changed.output;

  // A network option changed: depth and everything after it run again.
  const test::CommandResult depth_changed = FromSparse(Scene("images"), out, "--min_num_pixels 2 --num_views 2");
  ASSERT_EQ(depth_changed.exit_code, 0) << depth_changed.output;
  EXPECT_NE(depth_changed.output.find("undistort: done before, skipped"), std::string::npos) << depth_changed.output;
  EXPECT_NE(depth_changed.output.find("depth: done in"), std::string::npos) << depth_changed.output;
  EXPECT_NE(depth_changed.output.find("fusion: done in"), std::string::npos) << depth_changed.output;
  EXPECT_EQ(depth_changed.output.find("resumed"), std::string::npos) << "stale maps were reused\n"
                                                                     << depth_changed.output;

  // Back to the first options: the result is the first run's, byte for byte (deterministic for 2 threads).
  const test::CommandResult back = FromSparse(Scene("images"), out);
  ASSERT_EQ(back.exit_code, 0) << back.output;
  EXPECT_EQ(ReadBytes(out + "/fused.ply"), fused);
}

// Known poses without 3D points (a rig, a benchmark's exact cameras): the points are triangulated with the
// poses held (colmap point_triangulator), so depth ranges and view selection work, and the poses are kept.
TEST_F(PipelineTest, AModelWithoutPointsIsTriangulatedWithItsPosesHeld) {
  test::TempDir tmp;
  // The suite's scene (6 views 60 degrees apart at 160x120) has too few SIFT matches to triangulate from.
  WriteRingScene(tmp / "scene", 320, 240, 1);
  colmap::Reconstruction model = colmap::ReadSparseModel(tmp / "scene/sparse");
  ASSERT_FALSE(model.points3D.empty());
  model.points3D.clear();
  for (colmap::Image& image : model.images) image.points2D.clear();
  const std::string poses_only = tmp / "poses_only";
  colmap::WriteSparseModel(model, poses_only, colmap::ModelFormat::kText);
  const std::string out = tmp / "out";
  const test::CommandResult run =
      Pipeline(tmp / "scene/images", out, "--sparse " + Quote(poses_only) + " --stop_after depth");
  ASSERT_EQ(run.exit_code, 0) << run.output;
  EXPECT_NE(run.output.find("points triangulated with its poses held"), std::string::npos) << run.output;
  const colmap::Reconstruction result = colmap::ReadSparseModel(out + "/sparse");
  EXPECT_GT(result.points3D.size(), 50u);
  ASSERT_EQ(result.images.size(), model.images.size());
  for (const colmap::Image& image : model.images) {
    const int k = result.FindImageByName(image.name);
    ASSERT_GE(k, 0) << image.name;
    EXPECT_LT((result.images[k].pose.center() - image.pose.center()).norm(), 1e-6) << image.name;
  }
  EXPECT_EQ(CountFiles(out + "/stereo/depth_maps", ".geometric.bin"), 12);

  // The points came from matched features: another matcher makes other points, so the undistortion runs again.
  const test::CommandResult other_matcher =
      Pipeline(tmp / "scene/images", out, "--sparse " + Quote(poses_only) + " --stop_after undistort --matcher sequential");
  ASSERT_EQ(other_matcher.exit_code, 0) << other_matcher.output;
  EXPECT_NE(other_matcher.output.find("undistort: done in"), std::string::npos) << other_matcher.output;
  EXPECT_NE(ReadFile(out + "/.mvs2/undistort.done").find("sequential"), std::string::npos);
}

TEST_F(PipelineTest, AKilledRunLeavesNothingARerunTrusts) {
  test::TempDir tmp;
  const std::string reference = Reference(), out = tmp / "out";
  // Kill -9 as soon as the first depth map exists (or when the run ends first on a fast machine).
  const std::string command =
      Quote(test::BuildPath("pipelines/mvs2-pipeline")) + " " + Quote(Scene("images")) + " " + Quote(out) +
      " --weights " + Quote(*dir_ / "tiny.ckpt") + " --num_depths 16 --threads 2 --sparse " + Quote(Scene("sparse")) +
      " > " + Quote(tmp / "killed.log") + " 2>&1 & pid=$!; i=0; while [ $i -lt 2000 ]; do " +
      "if ls " + Quote(out) + "/stereo/depth_maps/*.photometric.bin >/dev/null 2>&1; then break; fi; " +
      "kill -0 $pid 2>/dev/null || break; sleep 0.01; i=$((i+1)); done; kill -9 $pid 2>/dev/null; wait $pid; echo rc=$?";
  const test::CommandResult killed = test::RunCommand(command);
  const bool was_killed = killed.output.find("rc=137") != std::string::npos;
  if (was_killed) {
    EXPECT_FALSE(fs::exists(out + "/.mvs2/depth.done")) << killed.output;
    EXPECT_FALSE(fs::exists(out + "/.mvs2/fusion.done"));
    EXPECT_FALSE(fs::exists(out + "/fused.ply"));
  } else {
    std::cout << "note: the run finished before it could be killed; checking the rerun only" << std::endl;
  }
  const test::CommandResult rerun = FromSparse(Scene("images"), out);
  ASSERT_EQ(rerun.exit_code, 0) << rerun.output;
  EXPECT_EQ(ReadBytes(out + "/fused.ply"), ReadBytes(reference + "/fused.ply"));
  EXPECT_EQ(ReadBytes(out + "/fused.ply.vis"), ReadBytes(reference + "/fused.ply.vis"));
}

// --overwrite takes OUT's lock before it removes anything: a pipeline still running there keeps its work (and
// its lock), and the second run stops with one line; so does `mvs2 sfm` on that folder.
TEST_F(PipelineTest, OverwriteNeverRemovesTheWorkOfARunningPipeline) {
  test::TempDir tmp;
  const std::string out = tmp / "out";
  CopyFolder(Reference(), out);
  CopyFolder(Scene("images"), tmp / "other");
  fs::remove(tmp / "other/0006.png");  // other photos: --overwrite would replace the reconstruction
  FileLock running(out + "/.mvs2/lock");  // what a running mvs2-pipeline holds
  ASSERT_TRUE(running.TryLock());
  ExpectOneLineError(FromSparse(tmp / "other", out, "--overwrite"),
                     "another mvs2-pipeline or mvs2 sfm is running in this folder");
  // `mvs2 sfm` takes the same lock: it would rewrite the database, the model and the images under the pipeline.
  const test::CommandResult sfm = test::RunCommand(Quote(test::BuildPath("pipelines/mvs2")) + " sfm --image_path " +
                                                   Quote(tmp / "other") + " --workspace_path " + Quote(out) + " 2>&1");
  EXPECT_NE(sfm.exit_code, 0) << sfm.output;
  EXPECT_EQ(sfm.output.rfind("error: ", 0), 0u) << sfm.output;
  EXPECT_EQ(std::count(sfm.output.begin(), sfm.output.end(), '\n'), 1) << sfm.output;
  EXPECT_NE(sfm.output.find(out + ": another mvs2-pipeline or mvs2 sfm is running in this folder"), std::string::npos)
      << sfm.output;
  for (const char* file : {"fused.ply", "fused.ply.vis", "report.html", ".mvs2/depth.done", ".mvs2/lock"}) {
    EXPECT_TRUE(fs::exists(fs::path(out) / file)) << file;
  }
}

// Depth maps are in the cameras' frames: another --align_to (here a model scaled by 2) recomputes them, even
// from the maps of an interrupted run, which are reused only under the same alignment.
TEST_F(PipelineTest, AnotherAlignmentRecomputesTheDepthMaps) {
  test::TempDir tmp;
  colmap::Reconstruction scaled = colmap::ReadSparseModel(Scene("sparse"));
  for (colmap::Image& image : scaled.images) image.pose = Pose::FromCenter(image.pose.R(), 2.0 * image.pose.center());
  for (colmap::Point3D& point : scaled.points3D) point.xyz *= 2.0;
  colmap::WriteSparseModel(scaled, tmp / "scaled", colmap::ModelFormat::kBinary);
  const std::string out = tmp / "out";
  const test::CommandResult first = FromSparse(Scene("images"), out, "--align_to " + Quote(Scene("sparse")));
  ASSERT_EQ(first.exit_code, 0) << first.output;
  const std::string map = colmap::MapPath(out, "0001.png", colmap::MapKind::kDepth, "photometric");
  const DepthMap before = colmap::ReadDepthMap(map);
  // As an interrupted depth stage leaves it: maps there, no record of the stage.
  fs::remove(out + "/.mvs2/depth.done");
  const test::CommandResult second = FromSparse(Scene("images"), out, "--align_to " + Quote(tmp / "scaled"));
  ASSERT_EQ(second.exit_code, 0) << second.output;
  EXPECT_NE(second.output.find("align: done in"), std::string::npos) << second.output;
  EXPECT_NE(second.output.find("depth: done in"), std::string::npos) << second.output;
  EXPECT_EQ(second.output.find("resumed"), std::string::npos) << second.output;
  const DepthMap after = colmap::ReadDepthMap(map);
  double ratio = 0;
  int n = 0;
  for (size_t p = 0; p < before.data().size(); ++p) {
    if (before.data()[p] > 0 && after.data()[p] > 0) {
      ratio += after.data()[p] / before.data()[p];
      ++n;
    }
  }
  ASSERT_GT(n, 1000);
  EXPECT_NEAR(ratio / n, 2.0, 0.1);  // the depths of the scaled frame
}

TEST_F(PipelineTest, AFolderOfOtherPhotosIsRefusedUnlessOverwrite) {
  test::TempDir tmp;
  const std::string out = tmp / "out";
  ASSERT_EQ(FromSparse(Scene("images"), out, "--stop_after check").exit_code, 0);
  // Other photos: one image changed.
  CopyFolder(Scene("images"), tmp / "other");
  WriteNoiseImage(tmp / "other/0003.png", 160, 120, 5);
  ExpectOneLineError(FromSparse(tmp / "other", out, "--stop_after check"), "holds a reconstruction of other photos");
  const test::CommandResult replaced = FromSparse(tmp / "other", out, "--stop_after check --overwrite");
  EXPECT_EQ(replaced.exit_code, 0) << replaced.output;
  // A non-empty folder the pipeline did not make.
  fs::create_directories(tmp / "mine");
  WriteTextFileAtomic(tmp / "mine/thesis.tex", "keep me");
  ExpectOneLineError(FromSparse(Scene("images"), tmp / "mine"), "was not made by mvs2-pipeline");
  EXPECT_TRUE(fs::exists(tmp / "mine/thesis.tex"));
}

TEST_F(PipelineTest, MissingOrEmptyImageFolder) {
  test::TempDir tmp;
  ExpectOneLineError(FromSparse(tmp / "nowhere", tmp / "out"), "the image folder does not exist");
  fs::create_directories(tmp / "empty");
  ExpectOneLineError(FromSparse(tmp / "empty", tmp / "out"), "the folder is empty");
  fs::create_directories(tmp / "texts");
  WriteTextFileAtomic(tmp / "texts/readme.txt", "no photos");
  ExpectOneLineError(FromSparse(tmp / "texts", tmp / "out"), "only other files: readme.txt");
}

TEST_F(PipelineTest, NonImageFilesAreSkippedWithAWarningThatListsThem) {
  test::TempDir tmp;
  CopyFolder(Scene("images"), tmp / "images");
  WriteTextFileAtomic(tmp / "images/notes.txt", "camera settings");
  WriteTextFileAtomic(tmp / "images/poses.csv", "1,2,3");
  const test::CommandResult result = FromSparse(tmp / "images", tmp / "out", "--stop_after check");
  ASSERT_EQ(result.exit_code, 0) << result.output;
  EXPECT_NE(result.output.find("skipped 2 non-image file(s) in " + (tmp / "images") + ": notes.txt, poses.csv"),
            std::string::npos)
      << result.output;
  EXPECT_NE(result.output.find("6 found"), std::string::npos) << result.output;
}

TEST_F(PipelineTest, UnreadableAndTruncatedImagesAreNamed) {
  test::TempDir tmp;
  CopyFolder(Scene("images"), tmp / "images");
  // A PNG cut in half, a file with an image extension holding text, and a JPEG cut short.
  const std::string png = ReadFile(tmp / "images/0002.png");
  WriteTextFileAtomic(tmp / "images/0002.png", png.substr(0, png.size() / 2));
  WriteTextFileAtomic(tmp / "images/0004.png", "this is not an image");
  const test::CommandResult result = FromSparse(tmp / "images", tmp / "out");
  ExpectOneLineError(result, "2 unreadable image(s)");
  EXPECT_NE(result.output.find("0002.png (truncated"), std::string::npos) << result.output;
  EXPECT_NE(result.output.find("0004.png (not a PNG file"), std::string::npos) << result.output;

  CopyFolder(Scene("images"), tmp / "jpegs");
  cv::Mat image = cv::imread(Scene("images/0001.png"));
  ASSERT_TRUE(cv::imwrite(tmp / "jpegs/0007.jpg", image));
  const std::string jpeg = ReadFile(tmp / "jpegs/0007.jpg");
  WriteTextFileAtomic(tmp / "jpegs/0007.jpg", jpeg.substr(0, jpeg.size() * 2 / 3));
  ExpectOneLineError(FromSparse(tmp / "jpegs", tmp / "out2"), "0007.jpg (truncated");
  // The complete JPEG passes.
  WriteTextFileAtomic(tmp / "jpegs/0007.jpg", jpeg);
  EXPECT_EQ(FromSparse(tmp / "jpegs", tmp / "out3", "--stop_after check").exit_code, 0);

  // A TIFF whose header claims 60000x60000 in 138 bytes: refused before any decoder allocates for it.
  CopyFolder(Scene("images"), tmp / "tiffs");
  WriteTextFileAtomic(tmp / "tiffs/0008.tif", colmap::testing::HandWrittenTiff(60000, 60000, 1, std::string(16, '\0')));
  const test::CommandResult tiff = FromSparse(tmp / "tiffs", tmp / "out4", "--stop_after check");
  ExpectOneLineError(tiff, "0008.tif (cannot decode TIFF");
}

TEST_F(PipelineTest, FewerThanThreeImages) {
  test::TempDir tmp;
  fs::create_directories(tmp / "two");
  fs::copy_file(Scene("images/0001.png"), tmp / "two/0001.png");
  fs::copy_file(Scene("images/0002.png"), tmp / "two/0002.png");
  ExpectOneLineError(FromSparse(tmp / "two", tmp / "out"), "found 2 image(s); multi-view stereo needs at least 3");
}

TEST_F(PipelineTest, MixedSizesNeedOneCameraPerImage) {
  test::TempDir tmp;
  CopyFolder(Scene("images"), tmp / "images");
  cv::Mat small;
  cv::resize(cv::imread(Scene("images/0006.png")), small, cv::Size(80, 60));
  ASSERT_TRUE(cv::imwrite(tmp / "images/0006.png", small));
  // Without --sparse: SfM would share one camera.
  const test::CommandResult result = Pipeline(tmp / "images", tmp / "out", "--stop_after check");
  ExpectOneLineError(result, "the images have 2 different sizes");
  EXPECT_NE(result.output.find("--single_camera 0"), std::string::npos);
  EXPECT_EQ(Pipeline(tmp / "images", tmp / "out", "--stop_after check --single_camera 0").exit_code, 0);
}

TEST_F(PipelineTest, ImagesLargerThanMaxImageSizeAreDownscaledWithANote) {
  test::TempDir tmp;
  const std::string out = tmp / "out";
  const test::CommandResult result = FromSparse(Scene("images"), out, "--max_image_size 100 --stop_after undistort");
  ASSERT_EQ(result.exit_code, 0) << result.output;
  EXPECT_NE(result.output.find("6 image(s) larger than --max_image_size 100"), std::string::npos) << result.output;
  const RgbImage image = colmap::ReadImage(out + "/images/0001.png");
  EXPECT_EQ(image.width(), 100);
  EXPECT_EQ(image.height(), 75);
}

TEST_F(PipelineTest, MissingWeights) {
  test::TempDir tmp;
  ExpectOneLineError(Pipeline(Scene("images"), tmp / "out", "", "", Quote(tmp / "none.pt")),
                     "none.pt: the network weights file does not exist");
  // No --weights and no default weights where they are looked for.
  ExpectOneLineError(Pipeline(Scene("images"), tmp / "out", "", "env MVS2_WEIGHTS=" + Quote(tmp / "default.pt"), ""),
                     "no network weights found");
  // Checked before any work: nothing was written.
  EXPECT_FALSE(fs::exists(tmp / "out"));
}

TEST_F(PipelineTest, NoColmap) {
  test::TempDir tmp;
  ExpectOneLineError(FromSparse(Scene("images"), tmp / "out", "--colmap_path /nonexistent/bin/colmap"),
                     "colmap binary '/nonexistent/bin/colmap' does not exist");
  // A PATH without colmap (the pipeline binary is named by its full path).
  ExpectOneLineError(Pipeline(Scene("images"), tmp / "out", "", "env PATH=" + Quote(tmp.path())),
                     "'colmap' was not found on PATH");
}

TEST_F(PipelineTest, NoSpaceLeft) {
  test::TempDir tmp;
  const test::CommandResult result = FromSparse(Scene("images"), tmp / "out", "--min_free_space_gb 1e9");
  ExpectOneLineError(result, "no space left for the undistort stage");
  EXPECT_NE(result.output.find("GB free, it needs about 1000000000.00 GB"), std::string::npos) << result.output;
  EXPECT_FALSE(fs::exists(tmp / "out/.mvs2/undistort.done"));
}

TEST_F(PipelineTest, ImagesSfmCannotRegisterAreNamed) {
  test::TempDir tmp;
  fs::create_directories(tmp / "noise");
  for (int i = 0; i < 4; ++i) WriteNoiseImage(tmp / ("noise/n" + std::to_string(i) + ".png"), 200, 150, 10 + i);
  const test::CommandResult result = Pipeline(tmp / "noise", tmp / "out", "");
  ExpectOneLineError(result, "SfM could not register any of the 4 images");
  EXPECT_NE(result.output.find("n0.png, n1.png, n2.png, n3.png"), std::string::npos) << result.output;
}

// The matcher is the SfM stage's: the summary says which ran and why, another one reruns SfM, the same one
// does not, and the vocabulary tree built from the photos stays in OUT/.mvs2 for the next SfM of them.
TEST_F(PipelineTest, TheMatcherIsSaidAndRecordedAndAnotherOneRerunsSfm) {
  test::TempDir tmp;
  // 320 x 240: at 240 x 180 only about 30 of the 66 pairs verify, and colmap's mapper then failed to start a
  // model in about a third of the runs, whichever matcher ran.
  WriteRingScene(tmp / "scene", 320, 240, 1);
  const std::string images = tmp / "scene/images", out = tmp / "out";
  const test::CommandResult tree = Pipeline(images, out, "--stop_after sfm --exhaustive_max_images 8");
  ASSERT_EQ(tree.exit_code, 0) << tree.output;
  // The ring's views are named in order: auto's probe finds a sequence, matched sequentially with loop detection
  // through the tree built from the photos.
  EXPECT_NE(tree.output.find("sequential matcher (auto: 12 images, more than 8; the names are one numbered sequence"),
            std::string::npos)
      << tree.output;
  EXPECT_NE(tree.output.find(": a sequence, with loop detection)"), std::string::npos) << tree.output;
  EXPECT_NE(tree.output.find("(built)"), std::string::npos) << tree.output;
  ASSERT_TRUE(fs::is_directory(out + "/.mvs2/vocab_tree"));
  ASSERT_EQ(CountFiles(out + "/.mvs2/vocab_tree", ".bin"), 1);
  const fs::path tree_file = fs::directory_iterator(out + "/.mvs2/vocab_tree")->path();
  const fs::file_time_type built_at = fs::last_write_time(tree_file);
  EXPECT_NE(ReadFile(out + "/.mvs2/sfm.done").find("option.matcher=auto: spatial, sequential or vocab_tree"), std::string::npos);

  // A threshold on the same side changes nothing; exhaustive runs SfM again.
  const test::CommandResult same = Pipeline(images, out, "--stop_after sfm --exhaustive_max_images 9");
  ASSERT_EQ(same.exit_code, 0) << same.output;
  EXPECT_NE(same.output.find("sfm: done before, skipped"), std::string::npos) << same.output;
  const test::CommandResult exhaustive = Pipeline(images, out, "--stop_after sfm --matcher exhaustive");
  ASSERT_EQ(exhaustive.exit_code, 0) << exhaustive.output;
  EXPECT_NE(exhaustive.output.find("sfm: done in"), std::string::npos) << exhaustive.output;
  EXPECT_NE(exhaustive.output.find("exhaustive matcher (asked for), 66 pairs"), std::string::npos) << exhaustive.output;
  // Back to the tree: SfM again, with the tree reused.
  const test::CommandResult again = Pipeline(images, out, "--stop_after sfm --matcher vocab_tree");
  ASSERT_EQ(again.exit_code, 0) << again.output;
  EXPECT_NE(again.output.find("vocab_tree matcher (asked for)"), std::string::npos) << again.output;
  EXPECT_NE(again.output.find("(reused)"), std::string::npos) << again.output;
  EXPECT_NE(again.output.find(tree_file.string()), std::string::npos) << again.output;
  EXPECT_EQ(fs::last_write_time(tree_file), built_at);  // not written again
  EXPECT_EQ(CountFiles(out + "/.mvs2/vocab_tree", ".bin"), 1);

  ExpectOneLineError(Pipeline(images, out, "--matcher vocab"),
                     "--matcher must be auto, exhaustive, sequential, vocab_tree or spatial, got 'vocab'");
  ExpectOneLineError(Pipeline(images, out, "--vocab_tree_path " + Quote(tmp / "none.bin")),
                     "--vocab_tree_path " + tmp / "none.bin" + ": the vocabulary tree file does not exist");
  ExpectOneLineError(Pipeline(images, out, "--matcher spatial"),
                     "--matcher spatial: none of the 12 images has a GPS position in its EXIF");
}

// The example scripts of examples/, on the tiny scene with its exact model (no SfM).
TEST_F(PipelineTest, ExamplesRun) {
  test::TempDir tmp;
  const std::string env = "env MVS2_BIN_DIR=" + Quote(fs::path(test::BuildPath("pipelines/mvs2")).parent_path().string()) +
                          " MVS2_WEIGHTS=" + Quote(*dir_ / "tiny.ckpt") + " MESH=0 ";
  const std::string examples = test::SourceDir() + "/examples/";
  // An existing COLMAP project: images/ and sparse/0/.
  CopyFolder(Scene("images"), tmp / "project/images");
  CopyFolder(Scene("sparse"), tmp / "project/sparse/0");
  const test::CommandResult project = test::RunCommand(env + Quote(examples + "from_colmap_project.sh") + " " +
                                                       Quote(tmp / "project") + " " + Quote(tmp / "dense") +
                                                       " --num_depths 16 --threads 2");
  ASSERT_EQ(project.exit_code, 0) << project.output;
  EXPECT_TRUE(fs::is_regular_file(tmp / "dense/fused.ply"));
  EXPECT_TRUE(fs::is_regular_file(tmp / "dense/report.html"));
  // The drop-in COLMAP script (its SfM is skipped because the model exists), fused by colmap itself.
  const test::CommandResult dropin = test::RunCommand(env + Quote(examples + "colmap_dropin.sh") + " " +
                                                      Quote(tmp / "project/images") + " " + Quote(tmp / "project") +
                                                      " colmap");
  ASSERT_EQ(dropin.exit_code, 0) << dropin.output;
  EXPECT_EQ(CountFiles(tmp / "project/dense/stereo/depth_maps", ".geometric.bin"), 6);
  EXPECT_TRUE(fs::is_regular_file(tmp / "project/dense/fused.ply"));
}

// A mask per photo whose left `masked_columns` columns are zero (and the rest 255).
void WriteLeftMask(const std::string& path, int width, int height, int masked_columns) {
  Mask mask(width, height, 255);
  for (int r = 0; r < height; ++r)
    for (int c = 0; c < masked_columns; ++c) mask.at(r, c) = 0;
  colmap::WriteMask(path, mask);
}

// --mask_path: the masks are undistorted into the workspace, masked pixels get no depth, no fused point comes
// from them, a photo without a mask is used whole (with a note), and a changed mask reruns from the
// undistortion on.
TEST_F(PipelineTest, MasksKeepTheirPixelsOutOfDepthAndFusion) {
  test::TempDir tmp;
  const std::string masks = tmp / "masks", out = tmp / "out";
  fs::create_directories(masks);
  const int masked = 60;  // of 160 columns
  for (int k = 1; k <= 5; ++k) WriteLeftMask(masks + "/000" + std::to_string(k) + ".png.png", 160, 120, masked);
  const test::CommandResult run = FromSparseTrained(out, "--mask_path " + Quote(masks));
  ASSERT_EQ(run.exit_code, 0) << run.output;
  EXPECT_NE(run.output.find("1 of 6 photos have no mask in " + masks + " and are used whole: 0006.png"),
            std::string::npos) << run.output;
  const colmap::Reconstruction model = colmap::ReadSparseModel(out + "/sparse");
  for (const colmap::Image& image : model.images) {
    const Mask mask = colmap::ReadMask(out + "/stereo/masks/" + image.name + ".png");
    ASSERT_EQ(mask.width(), 160) << image.name;
    ASSERT_EQ(mask.height(), 120) << image.name;
    const bool has_mask = image.name != "0006.png";
    EXPECT_EQ(mask.at(60, 10), has_mask ? 0 : 255) << image.name;
    EXPECT_EQ(mask.at(60, 150), 255) << image.name;
    for (const char* type : {"photometric", "geometric"}) {
      const DepthMap depth = colmap::ReadDepthMap(colmap::MapPath(out, image.name, colmap::MapKind::kDepth, type));
      int masked_with_depth = 0, kept_with_depth = 0;
      for (int r = 0; r < depth.height(); ++r) {
        for (int c = 0; c < depth.width(); ++c) {
          (mask.at(r, c) == 0 ? masked_with_depth : kept_with_depth) += depth.at(r, c) > 0;
        }
      }
      EXPECT_EQ(masked_with_depth, 0) << image.name << " " << type;
      EXPECT_GT(kept_with_depth, 100) << image.name << " " << type;
    }
  }
  // Every fused point comes from pixels no mask excludes in any view that saw it.
  const std::vector<FusedPoint> points = colmap::ReadFusedPly(out + "/fused.ply");
  ASSERT_GT(points.size(), 100u);
  const ViewSet views = colmap::ToViewSet(model);
  int from_masked = 0;
  for (const FusedPoint& p : points) {
    for (const uint32_t v : p.visibility) {
      if (views[v].name == "0006.png") continue;
      const Eigen::Vector2d px = views[v].camera.project(views[v].pose.apply(p.xyz.cast<double>()));
      from_masked += px.x() < masked - 1.5;
    }
  }
  EXPECT_EQ(from_masked, 0);
  const test::CommandResult unmasked = FromSparseTrained(tmp / "unmasked", "");
  ASSERT_EQ(unmasked.exit_code, 0) << unmasked.output;
  EXPECT_LT(points.size(), 0.9 * colmap::ReadFusedPly(tmp / "unmasked/fused.ply").size());
  const std::string report = ReadFile(out + "/report.html");
  EXPECT_NE(report.find("5 of 6 registered photos"), std::string::npos);

  // The same masks: nothing runs again. One changed mask: the undistortion and everything after it.
  const test::CommandResult again = FromSparseTrained(out, "--mask_path " + Quote(masks));
  ASSERT_EQ(again.exit_code, 0) << again.output;
  EXPECT_NE(again.output.find("fusion: done before, skipped"), std::string::npos) << again.output;
  WriteLeftMask(masks + "/0001.png.png", 160, 120, 100);
  const test::CommandResult changed = FromSparseTrained(out, "--mask_path " + Quote(masks));
  ASSERT_EQ(changed.exit_code, 0) << changed.output;
  EXPECT_NE(changed.output.find("undistort: done in"), std::string::npos) << changed.output;
  EXPECT_NE(changed.output.find("depth: done in"), std::string::npos) << changed.output;
  EXPECT_EQ(colmap::ReadMask(out + "/stereo/masks/0001.png.png").at(60, 80), 0);

  // A mask of another size than its photo is an error that names it.
  WriteLeftMask(masks + "/0002.png.png", 80, 60, 10);
  ExpectOneLineError(FromSparse(Scene("images"), out, "--mask_path " + Quote(masks)),
                     masks + "/0002.png.png: the mask is 80x60, but the photo 0002.png is 160x120");
  ExpectOneLineError(FromSparse(Scene("images"), out, "--mask_path " + Quote(tmp / "nowhere")),
                     "--mask_path " + (tmp / "nowhere") + ": the mask folder does not exist");
}

// The masks go through colmap's own undistortion, so they stay on their pixels under lens distortion and
// downscaling: a checkerboard mask on the raw photos, undistorted, matches the checkerboard seen through the
// undistorted camera (COLMAP's SIMPLE_RADIAL model, pixel centres at +0.5), and not the one merely resized.
TEST_F(PipelineTest, MasksAreUndistortedWithThePhotos) {
  test::TempDir tmp;
  colmap::Reconstruction model = colmap::ReadSparseModel(Scene("sparse"));
  const double k = 0.2;
  for (auto& [id, camera] : model.cameras) {
    // The synthetic photos are pinhole; calling them SIMPLE_RADIAL makes the undistorter warp them, which is
    // all this test needs: the masks must be warped the same way.
    camera = Camera(CameraModelId::kSimpleRadial, camera.width(), camera.height(),
                    {camera.fx(), camera.cx(), camera.cy(), k});
  }
  colmap::WriteSparseModel(model, tmp / "distorted", colmap::ModelFormat::kBinary);
  const std::string masks = tmp / "masks", out = tmp / "out";
  fs::create_directories(masks);
  auto checker = [](int col, int row) { return ((col / 16 + row / 16) % 2) ? 255 : 0; };
  for (const colmap::Image& image : model.images) {
    Mask mask(160, 120);
    for (int r = 0; r < 120; ++r)
      for (int c = 0; c < 160; ++c) mask.at(r, c) = checker(c, r);
    colmap::WriteMask(masks + "/" + image.name + ".png", mask);
  }
  const test::CommandResult run = Pipeline(Scene("images"), out,
                                           "--sparse " + Quote(tmp / "distorted") + " --mask_path " + Quote(masks) +
                                               " --max_image_size 128 --stop_after undistort");
  ASSERT_EQ(run.exit_code, 0) << run.output;
  const colmap::Reconstruction undistorted = colmap::ReadSparseModel(out + "/sparse");
  for (const colmap::Image& image : undistorted.images) {
    const Camera& pinhole = undistorted.cameras.at(image.camera_id);
    const Camera& raw = model.cameras.at(model.images[model.FindImageByName(image.name)].camera_id);
    const Mask mask = colmap::ReadMask(out + "/stereo/masks/" + image.name + ".png");
    ASSERT_EQ(mask.width(), pinhole.width()) << image.name;
    ASSERT_EQ(mask.height(), pinhole.height()) << image.name;
    EXPECT_EQ(std::max(mask.width(), mask.height()), 128) << image.name;
    int agree = 0, agree_resized = 0, inside = 0;
    for (int r = 0; r < mask.height(); ++r) {
      for (int c = 0; c < mask.width(); ++c) {
        const double x = (c + 0.5 - pinhole.cx()) / pinhole.fx(), y = (r + 0.5 - pinhole.cy()) / pinhole.fy();
        const double radial = 1 + k * (x * x + y * y);
        const double u = raw.fx() * x * radial + raw.cx(), v = raw.fy() * y * radial + raw.cy();
        if (u < 1 || v < 1 || u >= 159 || v >= 119) continue;  // outside the raw photo
        ++inside;
        agree += mask.at(r, c) == checker(int(u), int(v));
        agree_resized += mask.at(r, c) == checker(int((c + 0.5) * 160.0 / mask.width()),
                                                   int((r + 0.5) * 120.0 / mask.height()));
      }
    }
    ASSERT_GT(inside, mask.width() * mask.height() / 2) << image.name;
    EXPECT_GT(agree, 0.97 * inside) << image.name;
    EXPECT_LT(agree_resized, agree - 0.05 * inside) << image.name << ": the warp does not matter here";
  }
}

// --bbox and --bbox_path crop the fusion in the model's frame; the box is in the fusion's record (another box
// reruns only fusion and report) and on the report.
TEST_F(PipelineTest, ABoundingBoxCropsTheFusion) {
  test::TempDir tmp;
  const std::string out = tmp / "out";
  const test::CommandResult whole = FromSparseTrained(out, "");
  ASSERT_EQ(whole.exit_code, 0) << whole.output;
  const std::vector<FusedPoint> reference = colmap::ReadFusedPly(out + "/fused.ply");
  ASSERT_GT(reference.size(), 100u);
  Eigen::AlignedBox3f all;
  for (const FusedPoint& p : reference) all.extend(p.xyz);
  const Eigen::Vector3f lo = all.min() + 0.25f * all.sizes(), hi = all.max() - 0.25f * all.sizes();
  std::ostringstream arg;
  arg << lo.x() << "," << lo.y() << "," << lo.z() << "," << hi.x() << "," << hi.y() << "," << hi.z();
  const test::CommandResult run = FromSparseTrained(out, "--bbox " + arg.str());
  ASSERT_EQ(run.exit_code, 0) << run.output;
  EXPECT_NE(run.output.find("depth: done before, skipped"), std::string::npos) << run.output;
  EXPECT_NE(run.output.find("fusion: done in"), std::string::npos) << run.output;
  const std::vector<FusedPoint> cropped = colmap::ReadFusedPly(out + "/fused.ply");
  ASSERT_GT(cropped.size(), 10u);
  EXPECT_LT(cropped.size(), 0.9 * reference.size());
  const Eigen::AlignedBox3f box(lo, hi);
  for (const FusedPoint& p : cropped) EXPECT_TRUE(box.contains(p.xyz)) << p.xyz.transpose();
  const std::string report = ReadFile(out + "/report.html");
  EXPECT_NE(report.find("<th>bounding box</th>"), std::string::npos);
  EXPECT_NE(report.find("\"bbox\":[["), std::string::npos);  // drawn in the interactive view

  // The same box from a file, as COLMAP's --bbox_path takes it: the same record, nothing runs again.
  std::ofstream(tmp / "box.txt") << lo.x() << " " << lo.y() << " " << lo.z() << "\n" << hi.x() << " " << hi.y() << " "
                                 << hi.z() << "\n";
  const test::CommandResult from_file = FromSparseTrained(out, "--bbox_path " + Quote(tmp / "box.txt"));
  ASSERT_EQ(from_file.exit_code, 0) << from_file.output;
  EXPECT_NE(from_file.output.find("fusion: done before, skipped"), std::string::npos) << from_file.output;

  ExpectOneLineError(FromSparse(Scene("images"), out, "--bbox 1,2,3"), "--bbox '1,2,3': expected six numbers");
  ExpectOneLineError(FromSparse(Scene("images"), out, "--bbox 0,0,0,1,-1,1"), "--bbox: the minimum (0, 0, 0)");
  ExpectOneLineError(FromSparse(Scene("images"), out, "--bbox 0,0,0,1,1,1 --bbox_path " + Quote(tmp / "box.txt")),
                     "--bbox_path and --bbox both give a box");
  ExpectOneLineError(FromSparse(Scene("images"), out, "--bbox_path " + Quote(tmp / "none.txt")),
                     tmp / "none.txt" + ": cannot open the bounding box file");
}

// The one test with the real SfM: raw images of a small ring, plus one image that cannot be registered.
// A budget the scene does not fit in: the local executor runs depth in chunks of references (both passes) and
// fusion in tiles merged into fused.ply, and the cloud is the one-process cloud, byte for byte (the chunks' maps
// are the one process's, and the tiles merge into its order: docs/PIPELINE.md, "Chunks and tiles"). The stage
// records do not depend on the path, so a run under another budget resumes them.
TEST_F(PipelineTest, ASceneOverTheMemoryBudgetRunsInChunksAndTilesToTheSameCloud) {
  test::TempDir tmp;
  const test::CommandResult whole = FromSparseTrained(tmp / "whole", "");
  ASSERT_EQ(whole.exit_code, 0) << whole.output;
  EXPECT_NE(whole.output.find("memory: depth needs about"), std::string::npos) << whole.output;
  EXPECT_EQ(whole.output.find("chunked path"), std::string::npos) << whole.output;

  const std::string out = tmp / "chunked";
  const test::CommandResult chunked = FromSparseTrained(out, "--max_memory 0.01");
  ASSERT_EQ(chunked.exit_code, 0) << chunked.output;
  const std::regex depth_line(R"(memory: depth needs about [0-9.]+ GB in one process, the budget is 0.010 GB )"
                              R"(\(--max_memory\): chunked path, ([0-9]+) chunks of ([0-9]+) references)");
  std::smatch match;
  ASSERT_TRUE(std::regex_search(chunked.output, match, depth_line)) << chunked.output;
  const int num_chunks = std::stoi(match[1].str()), chunk_size = std::stoi(match[2].str());
  EXPECT_GE(num_chunks, 2);
  EXPECT_GE(num_chunks * chunk_size, 6);
  const std::regex fusion_line(R"(memory: fusion needs about [0-9.]+ GB in one process, the budget is 0.010 GB )"
                               R"(\(--max_memory\): chunked path, ([0-9]+) tiles merged into fused.ply)");
  ASSERT_TRUE(std::regex_search(chunked.output, match, fusion_line)) << chunked.output;
  const int num_tiles = std::stoi(match[1].str());
  EXPECT_GE(num_tiles, 2);
  // Both passes ran chunk by chunk, every tile was fused, and the summary says so.
  for (int c = 1; c <= num_chunks; ++c) {
    for (const char* pass : {"photometric", "geometric"}) {
      const std::string line = std::string("depth: ") + pass + " pass, chunk " + std::to_string(c) + "/" +
                               std::to_string(num_chunks);
      EXPECT_NE(chunked.output.find(line), std::string::npos) << line << "\n" << chunked.output;
    }
  }
  EXPECT_LT(chunked.output.find("depth: photometric pass, chunk " + std::to_string(num_chunks)),
            chunked.output.find("depth: geometric pass, chunk 1/"));
  EXPECT_NE(chunked.output.find("6 depth maps in " + std::to_string(num_chunks) + " chunks"), std::string::npos)
      << chunked.output;
  EXPECT_NE(chunked.output.find("fusion: tile " + std::to_string(num_tiles) + "/" + std::to_string(num_tiles)),
            std::string::npos)
      << chunked.output;
  EXPECT_NE(chunked.output.find("from " + std::to_string(num_tiles) + " tiles"), std::string::npos) << chunked.output;
  EXPECT_FALSE(fs::exists(out + "/fusion_tiles")) << "the tiles are intermediate";

  const std::string points = ReadBytes(tmp / "whole/fused.ply");
  ASSERT_GT(points.size(), 1000u);
  EXPECT_TRUE(points == ReadBytes(out + "/fused.ply")) << "the chunked cloud differs from the one-process cloud";
  EXPECT_TRUE(ReadBytes(tmp / "whole/fused.ply.vis") == ReadBytes(out + "/fused.ply.vis"));
  for (const char* map : {"depth_maps/0001.png.geometric.bin", "depth_maps/0004.png.photometric.bin",
                          "normal_maps/0006.png.geometric.bin", "occlusion_maps/0003.png.bin"}) {
    EXPECT_TRUE(ReadBytes(tmp / ("whole/stereo/" + std::string(map))) == ReadBytes(out + "/stereo/" + map)) << map;
  }

  // Resume: the records are the one-process records, so a run without the budget skips every stage.
  const test::CommandResult rerun = FromSparseTrained(out, "");
  ASSERT_EQ(rerun.exit_code, 0) << rerun.output;
  EXPECT_NE(rerun.output.find("depth: done before, skipped"), std::string::npos) << rerun.output;
  EXPECT_NE(rerun.output.find("fusion: done before, skipped"), std::string::npos) << rerun.output;
}

TEST_F(PipelineTest, ABadMaxMemoryIsRejected) {
  test::TempDir tmp;
  for (const char* bad : {"--max_memory 0", "--max_memory=-2", "--max_memory abc", "--max_memory 1GB",
                          "--max_memory nan", "--max_memory inf"}) {
    const test::CommandResult result = FromSparse(Scene("images"), tmp / "out", bad);
    SCOPED_TRACE(bad);
    ExpectOneLineError(result, "--max_memory");
    EXPECT_NE(result.output.find("expected a positive number of GB"), std::string::npos) << result.output;
    EXPECT_FALSE(fs::exists(tmp / "out")) << "rejected before any work";
  }
}

TEST_F(PipelineTest, RealSfmFromRawImagesNamesTheImageItCannotRegister) {
  test::TempDir tmp;
  WriteRingScene(tmp / "scene", 480, 360, 2);
  WriteNoiseImage(tmp / "scene/images/zz_noise.png", 480, 360, 99);
  // Masks through the SfM path too: colmap feature_extractor takes them (--ImageReader.mask_path), the noise
  // image is masked out whole, and the registered photos' masks are undistorted with them.
  const std::string masks = tmp / "masks";
  fs::create_directories(masks);
  for (const std::string& name : colmap::ListImages(tmp / "scene/images")) {
    WriteLeftMask(masks + "/" + name + ".png", 480, 360, name == "zz_noise.png" ? 480 : 8);
  }
  const std::string out = tmp / "out";
  const test::CommandResult result = Pipeline(tmp / "scene/images", out,
                                              "--max_image_size 240 --num_views 2 --min_num_pixels 2 --mask_path " +
                                                  Quote(masks) + " --align_to " + Quote(tmp / "scene/sparse"));
  ASSERT_EQ(result.exit_code, 0) << result.output;
  EXPECT_NE(result.output.find("13 found, 12 registered (not registered: zz_noise.png)"), std::string::npos)
      << result.output;
  EXPECT_NE(result.output.find("SfM could not register 1 image(s), left out: zz_noise.png"), std::string::npos)
      << result.output;
  EXPECT_NE(result.output.find("13 image(s) larger than --max_image_size 240"), std::string::npos) << result.output;
  EXPECT_EQ(CountFiles(out + "/stereo/depth_maps", ".geometric.bin"), 12);
  EXPECT_TRUE(fs::is_regular_file(out + "/fused.ply"));
  EXPECT_NE(ReadFile(out + "/report.html").find("zz_noise.png"), std::string::npos);
  const RgbImage image = colmap::ReadImage(out + "/images/0001.png");
  EXPECT_EQ(std::max(image.width(), image.height()), 240);
  EXPECT_EQ(CountFiles(out + "/stereo/masks", ".png"), 12);
  const Mask mask = colmap::ReadMask(out + "/stereo/masks/0001.png.png");
  EXPECT_EQ(mask.width(), image.width());
  EXPECT_EQ(mask.at(mask.height() / 2, 0), 0);  // the left 8 of 480 columns, 4 of 240 (before undistortion)
  EXPECT_EQ(mask.at(mask.height() / 2, mask.width() / 2), 255);
  // colmap found no feature on the masked-out noise image.
  EXPECT_TRUE(std::regex_search(ReadFile(out + "/sfm/logs/01_feature_extractor.log"),
                                std::regex("Name: +zz_noise\\.png\\n( +[A-Za-z ]+:.*\\n)*? +Features: +0\\n")))
      << ReadFile(out + "/sfm/logs/01_feature_extractor.log").substr(0, 3000);
  // --align_to: the workspace's cameras are in the scene's frame, within 0.5% of the ring's diameter.
  const colmap::Reconstruction exact = colmap::ReadSparseModel(tmp / "scene/sparse");
  const colmap::Reconstruction aligned = colmap::ReadSparseModel(out + "/sparse");
  ASSERT_EQ(aligned.images.size(), 12u);
  double diameter = 0, worst = 0;
  for (const colmap::Image& a : exact.images)
    for (const colmap::Image& b : exact.images) diameter = std::max(diameter, (a.pose.center() - b.pose.center()).norm());
  for (const colmap::Image& image : aligned.images) {
    const int e = exact.FindImageByName(image.name);
    ASSERT_GE(e, 0) << image.name;
    worst = std::max(worst, (image.pose.center() - exact.images[e].pose.center()).norm());
  }
  EXPECT_LT(worst, 0.005 * diameter) << "ring diameter " << diameter;
  EXPECT_NE(result.output.find("align: done in"), std::string::npos) << result.output;
}

}  // namespace
}  // namespace mvs2
