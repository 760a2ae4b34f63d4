// The `mvs2 synth` and `mvs2 eval` front ends, through the real binary.
#include <algorithm>
#include <filesystem>
#include <fstream>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "colmap_plugin/dense_io.h"
#include "colmap_plugin/sparse_model.h"
#include "core/file_io.h"
#include "tests/test_util.h"

namespace fs = std::filesystem;

namespace mvs2 {
namespace {

std::string Mvs2() { return test::BuildPath("pipelines/mvs2"); }

const char* const kSmall = " --views 4 --width 96 --height 72 --supersample 1 --gt_points 4000 --sparse_points 800 --quiet";

// Every command of `mvs2` that runs in it (not the ones handed to mvs2-network) answers --help with its usage.
TEST(CliSynthEval, EveryCommandPrintsItsHelp) {
  for (const char* command : {"synth", "eval", "sfm", "view_selection", "model_info", "model_converter",
                              "stereo_fusion"}) {
    const test::CommandResult help = test::RunCommand(Mvs2() + " " + command + " --help");
    EXPECT_EQ(help.exit_code, 0) << command << ": " << help.output;
    EXPECT_THAT(help.output, ::testing::HasSubstr("Usage: mvs2 " + std::string(command))) << help.output;
  }
}

TEST(CliSynthEval, SynthWritesTheLayoutAndEvalScoresIt) {
  test::TempDir dir;
  const test::CommandResult synth = test::RunCommand(Mvs2() + " synth --out " + dir / "scene" + kSmall);
  ASSERT_EQ(synth.exit_code, 0) << synth.output;
  EXPECT_NE(synth.output.find("4 views 96x72"), std::string::npos) << synth.output;
  for (const char* file : {"images/0001.png", "images/0004.png", "sparse/cameras.bin", "sparse/images.bin",
                           "sparse/points3D.bin", "gt/depth/0003.png.bin", "gt/normal/0003.png.bin", "gt/points.ply",
                           "gt/points.ply.vis", "gt/occlusion/0001.png--0002.png.png", "gt/occlusion/pairs.txt",
                           "scene.json"}) {
    EXPECT_TRUE(fs::exists(dir / ("scene/" + std::string(file)))) << file;
  }
  const colmap::Reconstruction model = colmap::ReadSparseModel(dir / "scene/sparse");
  EXPECT_EQ(model.images.size(), 4u);
  EXPECT_GT(model.points3D.size(), 150u);  // of 800 candidates; 4 views a quarter turn apart

  // A workspace whose predictions are the truth itself.
  fs::create_directories(dir / "ws/stereo/depth_maps");
  for (const colmap::Image& image : model.images) {
    fs::copy_file(dir / ("scene/gt/depth/" + image.name + ".bin"),
                  dir / ("ws/stereo/depth_maps/" + image.name + ".geometric.bin"));
  }
  const test::CommandResult depth =
      test::RunCommand(Mvs2() + " eval depth --gt " + dir / "scene" + " --pred " + dir / "ws" + " --json " + dir / "d.json");
  ASSERT_EQ(depth.exit_code, 0) << depth.output;
  EXPECT_NE(depth.output.find("overall"), std::string::npos) << depth.output;
  EXPECT_NE(ReadFile(dir / "d.json").find("\"completeness\": 1"), std::string::npos);

  const std::string points = dir / "scene/gt/points.ply";
  const test::CommandResult cloud = test::RunCommand(Mvs2() + " eval cloud --gt " + points + " --pred " + points +
                                                     " --bbox " + dir / "scene/scene.json" + " --json -");
  ASSERT_EQ(cloud.exit_code, 0) << cloud.output;
  EXPECT_NE(cloud.output.find("\"fscore\": 1"), std::string::npos) << cloud.output;
  const test::CommandResult table =
      test::RunCommand(Mvs2() + " eval cloud --gt " + points + " --pred " + points + " --tau 0.01 0.05");
  ASSERT_EQ(table.exit_code, 0) << table.output;
  EXPECT_NE(table.output.find("1.0000"), std::string::npos) << table.output;
  EXPECT_NE(table.output.find("0.05"), std::string::npos) << table.output;
}

TEST(CliSynthEval, SameBytesForOneOrTwoThreads) {
  test::TempDir dir;
  ASSERT_EQ(test::RunCommand(Mvs2() + " synth --out " + dir / "a" + kSmall + " --num_threads 1 --noise_sigma 3").exit_code, 0);
  ASSERT_EQ(test::RunCommand(Mvs2() + " synth --out " + dir / "b" + kSmall + " --num_threads 2 --noise_sigma 3").exit_code, 0);
  const test::CommandResult diff = test::RunCommand("diff -r " + dir / "a" + " " + dir / "b");
  EXPECT_EQ(diff.exit_code, 0) << diff.output;
}

TEST(CliSynthEval, BadInputsFailWithOneClearLine) {
  test::TempDir dir;
  ASSERT_EQ(test::RunCommand(Mvs2() + " synth --out " + dir / "scene" + kSmall).exit_code, 0);
  fs::create_directories(dir / "ws/stereo/depth_maps");

  auto expect_error = [](const std::string& command, int code, const std::string& needle) {
    const test::CommandResult r = test::RunCommand(command);
    EXPECT_EQ(r.exit_code, code) << command << "\n" << r.output;
    EXPECT_NE(r.output.find(needle), std::string::npos) << command << "\n" << r.output;
  };
  expect_error(Mvs2() + " eval depth --gt " + dir / "scene" + " --pred " + dir / "ws", 1,
               "missing predicted depth map");
  colmap::WriteDepthMap(dir / "ws/stereo/depth_maps/0001.png.geometric.bin", DepthMap(50, 50, 1.0f));
  expect_error(Mvs2() + " eval depth --gt " + dir / "scene" + " --pred " + dir / "ws" + " --skip_missing", 1,
               "size mismatch");
  expect_error(Mvs2() + " eval depth --gt " + dir / "scene" + " --pred " + dir / "ws" + " --type fancy", 1,
               "geometric or photometric");
  {
    std::ofstream out(dir / "notply.ply");
    out << "solid mesh\n";
  }
  {
    std::ofstream out(dir / "empty.ply");
    out << "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nend_header\n";
  }
  const std::string points = dir / "scene/gt/points.ply";
  expect_error(Mvs2() + " eval cloud --gt " + points + " --pred " + dir / "notply.ply", 1, "is not a PLY file");
  expect_error(Mvs2() + " eval cloud --gt " + points + " --pred " + dir / "empty.ply", 1, "is empty");
  expect_error(Mvs2() + " eval cloud --gt " + points + " --pred " + dir / "nothere.ply", 1, "does not exist");
  expect_error(Mvs2() + " eval cloud --gt " + points + " --pred " + points + " --bbox 1,2", 1, "needs 6");
  // Issue #17: a scene.json for --bbox is bounded; its errors name the file and stay one short line.
  {
    std::string numbers = "0";
    for (int i = 0; i < 200000; ++i) numbers += ",1";
    std::ofstream out(dir / "long.json");
    out << "{\"bbox_arg\": \"" << numbers << "\"}\n";
  }
  {
    std::ofstream out(dir / "bad.json");
    out << "{\"bbox_arg\": \"1,2,3\"}\n";
  }
  for (const char* name : {"long.json", "bad.json"}) {
    const test::CommandResult r =
        test::RunCommand(Mvs2() + " eval cloud --gt " + points + " --pred " + points + " --bbox " + dir / name);
    EXPECT_EQ(r.exit_code, 1) << r.output.substr(0, 500);
    EXPECT_NE(r.output.find(dir / name + ": "), std::string::npos) << r.output.substr(0, 500);
    EXPECT_LT(r.output.size(), 600u) << r.output.substr(0, 500);
    EXPECT_EQ(std::count(r.output.begin(), r.output.end(), '\n'), 1) << r.output.substr(0, 500);
  }
  expect_error(Mvs2() + " eval cloud --gt " + points, 2, "pred");
  expect_error(Mvs2() + " eval volume", 2, "expected 'depth' or 'cloud'");
  expect_error(Mvs2() + " synth --out " + dir / "x" + " --scene teapot", 1, "unknown scene 'teapot'");
  expect_error(Mvs2() + " synth --out " + dir / "x" + " --scene mesh", 1, "mesh");
  expect_error(Mvs2() + " synth --views 4", 2, "out");
}

}  // namespace
}  // namespace mvs2
