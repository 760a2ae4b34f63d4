// The sub-quadratic matchers against exhaustive matching, with the real colmap on a rendered scene: the
// vocabulary tree built from the scene's own features (pipeline_test checks its reuse), and the spatial matcher on photos that
// carry GPS in their EXIF (colmap_plugin/colmap_runner.h), and auto's probe of numbered names (sequential for a
// ring named in order, the tree for shuffled numbers). Small on purpose: 24 views of 320x240 and 512
// features each, the auto threshold lowered to 20; docs/BENCHMARKS.md has the 200-view comparison
// (bench/run_matcher_bench.sh).
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <iostream>
#include <memory>
#include <sstream>
#include <vector>

#include <gtest/gtest.h>

#include "colmap_plugin/colmap_runner.h"
#include "colmap_plugin/dense_io.h"
#include "colmap_plugin/exif_gps.h"
#include "colmap_plugin/sparse_model.h"
#include "core/file_io.h"
#include "pipelines/synth/render.h"
#include "pipelines/synth/writer.h"
#include "tests/test_util.h"

namespace fs = std::filesystem;

namespace mvs2 {
namespace {

constexpr int kViews = 24;

class MatchingTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = std::make_unique<test::TempDir>();
    WriteScene("hemisphere", kViews, *dir_ / "scene");
  }
  // A rendered scene of `views` views of 320x240 on camera path `path`, for SIFT matching only.
  static void WriteScene(const std::string& path, int views, const std::string& dir) {
    synth::SynthOptions options;
    options.path = path;
    options.num_views = views;
    options.width = 320;
    options.height = 240;
    options.supersample = 1;
    options.num_gt_points = 1000;
    options.occlusion_neighbors = 0;
    options.num_threads = 2;
    options.verbose = false;
    synth::WriteSynthScene(synth::RenderScene(options), dir);
  }
  static void TearDownTestSuite() { dir_.reset(); }

  static colmap::SfmOptions Options(const std::string& matcher) {
    colmap::SfmOptions options;
    options.matcher = matcher;
    options.exhaustive_max_images = 20;
    options.vocab_tree_num_images = 6;
    options.spatial_max_num_neighbors = 6;
    options.max_num_features = 512;
    options.num_threads = 2;
    options.max_image_size = 160;  // the undistorted copies are not looked at
    static std::ostringstream sink;
    options.progress.stream = &sink;
    return options;
  }

  static inline std::unique_ptr<test::TempDir> dir_;
};

size_t Pairs(size_t n) { return n * (n - 1) / 2; }

TEST_F(MatchingTest, VocabTreeAndSpatialRegisterWhatExhaustiveRegistersWithFewerPairs) {
  const std::string images = *dir_ / "scene/images";
  const colmap::SfmResult exhaustive = colmap::RunSfm(images, *dir_ / "exhaustive", Options("exhaustive"));
  std::cout << colmap::FormatSfmResult(exhaustive);
  EXPECT_EQ(exhaustive.matcher.matcher, "exhaustive");
  EXPECT_EQ(exhaustive.num_matched_pairs, Pairs(kViews));
  ASSERT_GE(exhaustive.registered_images.size(), static_cast<size_t>(kViews - 2));

  // auto above the threshold, no GPS in PNG files: the vocabulary tree, built from this scene's features into
  // WORKSPACE/.mvs2/vocab_tree.
  const std::string workspace = *dir_ / "vocab_tree";
  const colmap::SfmResult tree = colmap::RunSfm(images, workspace, Options("auto"));
  std::cout << colmap::FormatSfmResult(tree);
  // The names (0000.png, ...) are one numbered sequence, but the hemisphere's spiral puts consecutive views far
  // apart: the probe says it is not a sequence.
  EXPECT_EQ(tree.matcher.matcher, "vocab_tree");
  EXPECT_EQ(tree.matcher.reason.rfind("auto: 24 images, more than 20; the names are one numbered sequence", 0), 0u)
      << tree.matcher.reason;
  EXPECT_NE(tree.matcher.reason.find(": not a sequence"), std::string::npos) << tree.matcher.reason;
  EXPECT_EQ(tree.vocab_tree_origin, "built");
  EXPECT_EQ(fs::path(tree.vocab_tree_path).parent_path(), fs::path(workspace) / ".mvs2" / "vocab_tree");
  EXPECT_TRUE(fs::is_regular_file(tree.vocab_tree_path));
  ASSERT_EQ(tree.timings.size(), 6u);
  EXPECT_EQ(tree.timings[1].step, "matches_importer");
  EXPECT_EQ(tree.timings[2].step, "vocab_tree_builder");
  EXPECT_EQ(tree.timings[3].step, "vocab_tree_matcher");
  EXPECT_LE(tree.num_matched_pairs, static_cast<size_t>(kViews * 6 + 20 + 12));  // and the probe's pairs
  EXPECT_LT(tree.num_matched_pairs, Pairs(kViews) * 6 / 10);
  const long registered_difference = static_cast<long>(tree.registered_images.size()) -
                                     static_cast<long>(exhaustive.registered_images.size());
  EXPECT_LE(std::abs(registered_difference), 2) << tree.registered_images.size() << " against "
                                                << exhaustive.registered_images.size();
  // Nothing but the tree in the cache: no temporary left.
  size_t files = 0;
  for (const auto& entry : fs::directory_iterator(fs::path(tree.vocab_tree_path).parent_path())) {
    ++files;
    EXPECT_EQ(entry.path(), fs::path(tree.vocab_tree_path));
  }
  EXPECT_EQ(files, 1u);

  // The same photos as JPEG with GPS in their EXIF: the exact camera centres, 1 scene unit = 10 m, east north
  // up = x y z. auto picks the spatial matcher.
  const colmap::Reconstruction exact = colmap::ReadSparseModel(*dir_ / "scene/sparse");
  const std::string gps_images = *dir_ / "gps_images";
  CreateDirectories(gps_images);
  const colmap::GpsPosition origin{47.3769, 8.5417, 400.0};
  for (const colmap::Image& image : exact.images) {
    const std::string jpeg = gps_images + "/" + fs::path(image.name).stem().string() + ".jpg";
    colmap::WriteImage(jpeg, colmap::ReadImage(images + "/" + image.name));
    const colmap::GpsPosition gps = colmap::GpsFromLocal(origin, 10.0 * image.pose.center());
    WriteTextFileAtomic(jpeg, colmap::AddExifGps(ReadFile(jpeg), gps));
  }
  const colmap::SfmResult spatial = colmap::RunSfm(gps_images, *dir_ / "spatial", Options("auto"));
  std::cout << colmap::FormatSfmResult(spatial);
  EXPECT_EQ(spatial.matcher.matcher, "spatial");
  EXPECT_EQ(spatial.num_images_with_gps, static_cast<size_t>(kViews));
  EXPECT_EQ(spatial.timings[1].step, "spatial_matcher");
  EXPECT_LE(spatial.num_matched_pairs, static_cast<size_t>(kViews * 6));
  EXPECT_LT(spatial.num_matched_pairs, Pairs(kViews) * 6 / 10);
  const long spatial_difference = static_cast<long>(spatial.registered_images.size()) -
                                  static_cast<long>(exhaustive.registered_images.size());
  EXPECT_LE(std::abs(spatial_difference), 2) << spatial.registered_images.size() << " against "
                                             << exhaustive.registered_images.size();
}

// auto on a ring of views named in order, as video frames are: the probe finds consecutive views matching and
// opposite ones not, and picks sequential (with loop detection), which registers what exhaustive matching does;
// the same photos under shuffled numbers are not a sequence, and get the tree.
TEST_F(MatchingTest, AutoPicksSequentialForFramesInOrderAndNotForShuffledNames) {
  constexpr int kFrames = 28;
  WriteScene("ring", kFrames, *dir_ / "ring");
  const std::string images = *dir_ / "ring/images";
  colmap::SfmOptions options = Options("auto");
  options.sequential_overlap = 5;

  const colmap::SfmResult exhaustive = colmap::RunSfm(images, *dir_ / "ring_exhaustive", Options("exhaustive"));
  ASSERT_GE(exhaustive.registered_images.size(), static_cast<size_t>(kFrames - 2));
  const colmap::SfmResult frames = colmap::RunSfm(images, *dir_ / "ring_auto", options);
  std::cout << colmap::FormatSfmResult(frames);
  EXPECT_EQ(frames.matcher.matcher, "sequential") << frames.matcher.reason;
  EXPECT_NE(frames.matcher.reason.find("the names are one numbered sequence"), std::string::npos);
  EXPECT_NE(frames.matcher.reason.find(": a sequence, with loop detection"), std::string::npos) << frames.matcher.reason;
  EXPECT_EQ(frames.timings[1].step, "matches_importer");
  EXPECT_EQ(frames.timings[2].step, "vocab_tree_builder");  // for the loop detection
  EXPECT_EQ(frames.timings[3].step, "sequential_matcher");
  EXPECT_LT(frames.num_matched_pairs, Pairs(kFrames) * 6 / 10);
  const long difference = static_cast<long>(frames.registered_images.size()) -
                          static_cast<long>(exhaustive.registered_images.size());
  EXPECT_LE(std::abs(difference), 2) << frames.registered_images.size() << " against "
                                     << exhaustive.registered_images.size();

  // The same photos numbered in a random order: consecutive names are unrelated views.
  const std::string shuffled = *dir_ / "ring_shuffled_images";
  CreateDirectories(shuffled);
  std::vector<std::string> names;
  for (const auto& entry : fs::directory_iterator(images)) names.push_back(entry.path().filename().string());
  std::sort(names.begin(), names.end());
  ASSERT_EQ(names.size(), static_cast<size_t>(kFrames));
  std::vector<int> order(kFrames);
  for (int i = 0; i < kFrames; ++i) order[i] = (i * 11) % kFrames;  // 11 and 28 coprime: a permutation
  for (int i = 0; i < kFrames; ++i) {
    char name[32];
    std::snprintf(name, sizeof(name), "IMG_%04d.png", order[i] + 1);
    fs::copy_file(fs::path(images) / names[i], fs::path(shuffled) / name);
  }
  const colmap::SfmResult photos = colmap::RunSfm(shuffled, *dir_ / "ring_shuffled", options);
  std::cout << colmap::FormatSfmResult(photos);
  EXPECT_EQ(photos.matcher.matcher, "vocab_tree") << photos.matcher.reason;
  EXPECT_NE(photos.matcher.reason.find(": not a sequence"), std::string::npos) << photos.matcher.reason;
}

}  // namespace
}  // namespace mvs2
