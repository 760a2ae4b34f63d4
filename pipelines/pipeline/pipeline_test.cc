// mvs2-pipeline end to end, run as the real binary on tiny synthetic scenes: the stages, resuming, option
// changes, interrupted runs, and every kind of bad input. Most tests start from the scene's exact sparse model
// (--sparse) so they do not depend on SfM at tiny sizes; one runs the real SfM. The network is a small
// untrained model saved by the test: these tests check the plumbing, network/ and the training tests check
// the depth quality.
#include <filesystem>
#include <fstream>
#include <random>
#include <regex>

#include <gtest/gtest.h>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <torch/torch.h>

#include "colmap_plugin/dense_io.h"
#include "colmap_plugin/sparse_model.h"
#include "core/file_io.h"
#include "network/checkpoint.h"
#include "pipelines/pipeline/pipeline.h"
#include "pipelines/synth/render.h"
#include "pipelines/synth/writer.h"
#include "tests/test_util.h"

namespace fs = std::filesystem;

namespace mvs2 {
namespace {

network::NetworkOptions TinyNetwork() {
  network::NetworkOptions options;
  options.num_depths = 16;
  options.base_channels = 2;
  options.feature_channels = 4;
  options.guidance_channels = 4;
  options.regularizer_channels = 2;
  options.spn_iterations = 2;
  return options;
}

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
    synth::SynthOptions options;
    options.num_views = 6;
    options.width = 160;
    options.height = 120;
    options.supersample = 1;
    options.num_sparse_points = 1500;
    options.num_gt_points = 3000;
    options.occlusion_neighbors = 0;
    options.num_threads = 2;
    options.verbose = false;
    synth::WriteSynthScene(synth::RenderScene(options), *dir_ / "scene");
    torch::manual_seed(3);
    network::MVS2Net model(TinyNetwork());
    model->eval();
    network::SaveCheckpoint(*dir_ / "tiny.ckpt", model);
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

  // Same command: every stage is skipped and nothing is rewritten.
  const auto fused_time = fs::last_write_time(out + "/fused.ply");
  const test::CommandResult again = FromSparse(Scene("images"), out);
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

// The one test with the real SfM: raw images of a small ring, plus one image that cannot be registered.
TEST_F(PipelineTest, RealSfmFromRawImagesNamesTheImageItCannotRegister) {
  test::TempDir tmp;
  WriteRingScene(tmp / "scene", 480, 360, 2);
  WriteNoiseImage(tmp / "scene/images/zz_noise.png", 480, 360, 99);
  const std::string out = tmp / "out";
  const test::CommandResult result = Pipeline(tmp / "scene/images", out,
                                              "--max_image_size 240 --num_views 2 --min_num_pixels 2 --align_to " +
                                                  Quote(tmp / "scene/sparse"));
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
