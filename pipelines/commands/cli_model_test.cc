// `mvs2 model_converter` and `mvs2 model_info`, run as the real built binary.
#include <algorithm>
#include <filesystem>
#include <iomanip>
#include <sstream>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "colmap_plugin/dense_io.h"
#include "colmap_plugin/depth_range.h"
#include "colmap_plugin/sparse_model.h"
#include "colmap_plugin/testing.h"
#include "colmap_plugin/view_selection.h"
#include "core/file_io.h"
#include "tests/test_util.h"

namespace fs = std::filesystem;

namespace mvs2 {
namespace colmap {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;

test::CommandResult Mvs2(const std::string& args) { return test::RunCommand(test::BuildPath("pipelines/mvs2") + " " + args); }

TEST(CliModelTest, ModelConverterRoundTripsAndColmapAgrees) {
  const Reconstruction model = testing::MakeRandomModel(9, 40);
  test::TempDir dir;
  WriteSparseModel(model, dir / "in/0", ModelFormat::kBinary);
  // The parent folder of 0/ is accepted, as colmap's sparse/ output.
  test::CommandResult r = Mvs2("model_converter --input_path " + (dir / "in") + " --output_path " + (dir / "txt") +
                               " --output_type TXT");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(fs::exists(dir / "txt/images.txt"));
  r = Mvs2("model_converter --input_path " + (dir / "txt") + " --output_path " + (dir / "bin") + " --output_type bin");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  testing::ExpectModelsNear(model, ReadSparseModel(dir / "bin"), 0.0, "mvs2 bin -> txt -> bin");
  // colmap reads our text output and writes the same model.
  CreateDirectories(dir / "colmap");
  r = test::RunCommand("colmap model_converter --input_path " + (dir / "txt") + " --output_path " + (dir / "colmap") +
                       " --output_type BIN");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  testing::ExpectModelsNear(model, ReadSparseModel(dir / "colmap"), 1e-12, "colmap reads mvs2 txt");
  // PLY: the sparse points with their colours.
  r = Mvs2("model_converter --input_path " + (dir / "bin") + " --output_path " + (dir / "points.ply") +
           " --output_type PLY");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const std::vector<FusedPoint> ply = ReadFusedPly(dir / "points.ply");
  ASSERT_EQ(ply.size(), model.points3D.size());
  for (size_t i = 0; i < ply.size(); ++i) {
    EXPECT_EQ(ply[i].xyz, model.points3D[i].xyz.cast<float>());
    EXPECT_EQ(ply[i].rgb, model.points3D[i].rgb);
  }
  // colmap's own PLY export has the same header.
  r = test::RunCommand("colmap model_converter --input_path " + (dir / "bin") + " --output_path " +
                       (dir / "colmap.ply") + " --output_type PLY");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const std::string theirs = ReadFile(dir / "colmap.ply"), ours = ReadFile(dir / "points.ply");
  EXPECT_EQ(ours.substr(0, ours.find("end_header")), theirs.substr(0, theirs.find("end_header")));
}

TEST(CliModelTest, ModelConverterErrorsAreOneClearLine) {
  test::TempDir dir;
  const Reconstruction model = testing::MakeRandomModel(3, 5);
  WriteSparseModel(model, dir / "m", ModelFormat::kBinary);
  const std::string bytes = ReadFile(dir / "m/points3D.bin");
  WriteTextFileAtomic(dir / "m/points3D.bin", bytes.substr(0, bytes.size() - 3));
  test::CommandResult r = Mvs2("model_converter --input_path " + (dir / "m") + " --output_path " + (dir / "o") +
                               " --output_type TXT");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.output, HasSubstr("error: "));
  EXPECT_THAT(r.output, HasSubstr("points3D.bin: point3D "));
  EXPECT_THAT(r.output, HasSubstr("truncated"));
  EXPECT_EQ(std::count(r.output.begin(), r.output.end(), '\n'), 1);
  EXPECT_FALSE(fs::exists(dir / "o/images.txt"));  // nothing written from a bad model
  r = Mvs2("model_converter --input_path " + (dir / "m") + " --output_path " + (dir / "o") + " --output_type NVM");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.output, HasSubstr("--output_type must be BIN, TXT or PLY, got 'NVM'"));
  r = Mvs2("model_converter --input_path " + (dir / "m"));
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_THAT(r.output, HasSubstr("output_path"));
  r = Mvs2("model_converter --help");
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_THAT(r.output, HasSubstr("--output_type"));
}

TEST(CliModelTest, ModelInfoReportsCountsTracksAndDepthRanges) {
  testing::RingSceneOptions scene;
  scene.num_images = 7;
  scene.num_points = 300;
  const Reconstruction model = testing::MakeRingScene(scene);
  test::TempDir dir;
  WriteSparseModel(model, dir / "sparse", ModelFormat::kText);
  const test::CommandResult r = Mvs2("model_info --input_path " + (dir / "sparse"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  size_t track_sum = 0;
  for (const Point3D& p : model.points3D) track_sum += p.track.size();
  std::ostringstream expected_track;
  expected_track << std::fixed << std::setprecision(4) << static_cast<double>(track_sum) / model.points3D.size();
  EXPECT_THAT(r.output, HasSubstr("Cameras: 1\n"));
  EXPECT_THAT(r.output, HasSubstr("Registered images: 7\n"));
  EXPECT_THAT(r.output, HasSubstr("Points: " + std::to_string(model.points3D.size()) + "\n"));
  EXPECT_THAT(r.output, HasSubstr("Mean track length: " + expected_track.str() + "\n"));
  EXPECT_THAT(r.output, HasSubstr("camera 1: PINHOLE 320x240"));
  const std::vector<DepthRange> ranges = ComputeDepthRanges(model, DepthRangeOptions());
  for (size_t i = 0; i < model.images.size(); ++i) {
    std::ostringstream line;
    line << std::fixed << std::setprecision(4) << "image " << model.images[i].image_id << " " << model.images[i].name
         << ": camera 1, ";
    EXPECT_THAT(r.output, HasSubstr(line.str()));
    std::ostringstream range;
    range << std::fixed << std::setprecision(4) << "depth range [" << ranges[i].depth_min << ", " << ranges[i].depth_max << "]";
    EXPECT_THAT(r.output, HasSubstr(range.str()));
  }
  EXPECT_THAT(r.output, Not(HasSubstr("warning")));
  // Depth range options on the command line; a view with too few points is flagged.
  const test::CommandResult strict = Mvs2("model_info --input_path " + (dir / "sparse") +
                                          " --DepthRange.min_num_points 100000");
  EXPECT_EQ(strict.exit_code, 1);
  EXPECT_THAT(strict.output, HasSubstr("cannot derive any depth range"));
}

TEST(CliModelTest, ViewSelectionReplacesUndistorterDefaultButKeepsUserConfig) {
  testing::RingSceneOptions scene;
  scene.num_images = 8;
  const Reconstruction model = testing::MakeRingScene(scene);
  test::TempDir dir;
  WriteSparseModel(model, dir / "ws/sparse", ModelFormat::kBinary);
  CreateDirectories(dir / "ws/stereo");
  std::string undistorter_default;
  for (const Image& image : model.images) undistorter_default += image.name + "\n__auto__, 20\n";
  WriteTextFileAtomic(dir / "ws/stereo/patch-match.cfg", undistorter_default);
  test::CommandResult r = Mvs2("view_selection --workspace_path " + (dir / "ws") +
                               " --ViewSelection.num_neighbors 3 --ViewSelection.min_score 0");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("wrote "));
  EXPECT_THAT(r.output, HasSubstr("8 of 8 images have source views"));
  ViewSelectionOptions options;
  options.num_neighbors = 3;
  options.min_score = 0;
  const std::vector<PatchMatchEntry> written = ReadPatchMatchConfig(dir / "ws/stereo/patch-match.cfg");
  const std::vector<PatchMatchEntry> expected = ToPatchMatchEntries(model, SelectViews(model, options));
  ASSERT_EQ(written.size(), expected.size());
  for (size_t i = 0; i < written.size(); ++i) EXPECT_EQ(written[i].src_images, expected[i].src_images);
  // A user's explicit file is read, not replaced.
  const std::string user = "view_000.png\nview_004.png\n";
  WriteTextFileAtomic(dir / "ws/stereo/patch-match.cfg", user);
  r = Mvs2("view_selection --workspace_path " + (dir / "ws"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("read the user's"));
  EXPECT_THAT(r.output, HasSubstr("1 of 8 images have source views"));
  EXPECT_EQ(ReadFile(dir / "ws/stereo/patch-match.cfg"), user);
  WriteTextFileAtomic(dir / "ws/stereo/patch-match.cfg", "view_000.png\nmissing.png\n");
  r = Mvs2("view_selection --workspace_path " + (dir / "ws"));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.output, HasSubstr("'missing.png' is not an image of the sparse model"));
}

TEST(CliModelTest, SfmReportsAFailingColmapStep) {
  test::TempDir dir;
  CreateDirectories(dir / "images");
  const RgbImage image(4, 4, 7);
  WriteImage(dir / "images/a.png", image);
  WriteImage(dir / "images/b.png", image);
  WriteTextFileAtomic(dir / "fake", "#!/bin/sh\necho \"$1: cannot open database\"\nexit 5\n");
  fs::permissions(dir / "fake", fs::perms::owner_all);
  const test::CommandResult r = Mvs2("sfm --image_path " + (dir / "images") + " --workspace_path " + (dir / "ws") +
                                     " --colmap_path " + (dir / "fake"));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_THAT(r.output, HasSubstr("colmap feature_extractor failed with exit code 5"));
  EXPECT_THAT(r.output, HasSubstr("feature_extractor: cannot open database"));
  const test::CommandResult missing = Mvs2("sfm --image_path " + (dir / "images") + " --workspace_path " +
                                           (dir / "ws") + " --colmap_path no-such-colmap");
  EXPECT_EQ(missing.exit_code, 1);
  EXPECT_THAT(missing.output, HasSubstr("apt-get install colmap"));
}

}  // namespace
}  // namespace colmap
}  // namespace mvs2
