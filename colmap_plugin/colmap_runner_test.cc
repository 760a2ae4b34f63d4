#include "colmap_plugin/colmap_runner.h"

#include <sys/stat.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "colmap_plugin/alignment.h"
#include "colmap_plugin/dense_io.h"
#include "colmap_plugin/sparse_model.h"
#include "colmap_plugin/testing.h"
#include "core/error.h"
#include "core/file_io.h"
#include "tests/test_util.h"

namespace fs = std::filesystem;

namespace mvs2 {
namespace colmap {
namespace {

using ::testing::AllOf;
using ::testing::HasSubstr;
using ::testing::ThrowsMessage;

void WriteScript(const std::string& path, const std::string& body) {
  WriteTextFileAtomic(path, "#!/bin/sh\n" + body);
  ::chmod(path.c_str(), 0755);
}

void WriteTinyImages(const std::string& dir, int count) {
  CreateDirectories(dir);
  const RgbImage image(8, 6, 100);
  for (int i = 0; i < count; ++i) WriteImage(dir + "/img" + std::to_string(i) + ".png", image);
}

SfmOptions QuietOptions() {
  SfmOptions options;
  static std::ostringstream sink;
  options.progress.stream = &sink;
  return options;
}

TEST(ColmapRunnerTest, MissingBinaryTellsHowToInstall) {
  EXPECT_THAT([] { FindColmapBinary("colmap-not-installed-anywhere"); },
              ThrowsMessage<Error>(AllOf(HasSubstr("not found on PATH"), HasSubstr("apt-get install colmap"))));
  EXPECT_THAT([] { FindColmapBinary("/nonexistent/colmap"); },
              ThrowsMessage<Error>(HasSubstr("does not exist or is not executable")));
  EXPECT_TRUE(fs::path(FindColmapBinary("colmap")).is_absolute());
  test::TempDir dir;
  WriteTinyImages(dir / "images", 2);
  SfmOptions options = QuietOptions();
  options.colmap_binary = "colmap-not-installed-anywhere";
  EXPECT_THAT([&] { RunSfm(dir / "images", dir / "ws", options); },
              ThrowsMessage<Error>(HasSubstr("apt-get install colmap")));
}

TEST(ColmapRunnerTest, OptionsCheckNamesTheField) {
  SfmOptions options;
  EXPECT_NO_THROW(options.Check());
  options.matcher = "vocab";
  EXPECT_THAT([&] { options.Check(); },
              ThrowsMessage<Error>(HasSubstr("matcher must be auto, exhaustive, sequential, vocab_tree or spatial, "
                                             "got 'vocab'")));
  options = SfmOptions();
  options.vocab_tree_path = "/nonexistent/tree.bin";
  EXPECT_THAT([&] { options.Check(); },
              ThrowsMessage<Error>(HasSubstr("/nonexistent/tree.bin: the vocabulary tree file does not exist")));
  options = SfmOptions();
  options.camera_model = "PINHOL";
  EXPECT_THAT([&] { options.Check(); }, ThrowsMessage<Error>(HasSubstr("camera_model 'PINHOL'")));
  options = SfmOptions();
  options.max_image_size = 3;
  EXPECT_THAT([&] { options.Check(); }, ThrowsMessage<Error>(HasSubstr("max_image_size")));
  options = SfmOptions();
  options.extra_args["patch_match_stereo"] = {"--x"};
  EXPECT_THAT([&] { options.Check(); }, ThrowsMessage<Error>(HasSubstr("unknown step 'patch_match_stereo'")));
}

TEST(ColmapRunnerTest, FailedStepNamesStepExitCodeAndLogTail) {
  test::TempDir dir;
  WriteTinyImages(dir / "images", 3);
  WriteScript(dir / "fake_colmap", "echo \"step $1 starting\"\necho 'first line'\necho 'E1213 bad thing happened' >&2\nexit 3\n");
  SfmOptions options = QuietOptions();
  options.colmap_binary = dir / "fake_colmap";
  try {
    RunSfm(dir / "images", dir / "ws", options);
    FAIL() << "no error";
  } catch (const Error& e) {
    const std::string message = e.what();
    EXPECT_THAT(message, HasSubstr("colmap feature_extractor failed with exit code 3"));
    EXPECT_THAT(message, HasSubstr(dir / "ws/sfm/logs/01_feature_extractor.log"));
    EXPECT_THAT(message, HasSubstr("E1213 bad thing happened"));
    EXPECT_THAT(message, HasSubstr("step feature_extractor starting"));
  }
  // The log holds the command line too.
  EXPECT_THAT(ReadFile(dir / "ws/sfm/logs/01_feature_extractor.log"), HasSubstr("--SiftExtraction.use_gpu 0"));
}

TEST(ColmapRunnerTest, KeepsTheLargestModelAndReportsDroppedImages) {
  // A stand-in colmap whose mapper leaves two models: 0 with 2 images, 1 with 4 of the 5 inputs.
  test::TempDir dir;
  WriteTinyImages(dir / "images", 5);
  Reconstruction small = testing::MakeRingScene({});
  Reconstruction large = small;
  small.images.resize(2);
  large.images.resize(4);
  for (Reconstruction* model : {&small, &large}) {
    for (size_t i = 0; i < model->images.size(); ++i) model->images[i].name = "img" + std::to_string(i) + ".png";
    // Keep only points whose whole track survives.
    std::vector<Point3D> kept;
    for (const Point3D& p : model->points3D) {
      bool ok = true;
      for (const TrackElement& e : p.track) ok = ok && e.image_id <= model->images.size();
      if (ok) kept.push_back(p);
      if (!ok) {
        for (const TrackElement& e : p.track) {
          if (e.image_id <= model->images.size()) model->images[e.image_id - 1].points2D[e.point2D_idx].point3D_id = kInvalidPoint3DId;
        }
      }
    }
    model->points3D = kept;
  }
  large.images[3].name = "img4.png";  // img3 is the one dropped
  WriteSparseModel(small, dir / "models/0", ModelFormat::kBinary);
  WriteSparseModel(large, dir / "models/1", ModelFormat::kText);
  WriteScript(dir / "fake_colmap",
              "step=$1; shift\nout=''\nwhile [ $# -gt 0 ]; do [ \"$1\" = --output_path ] && out=$2; shift; done\n"
              "echo \"fake $step\"\n"
              "if [ $step = mapper ]; then cp -r " + (dir / "models") + "/0 " + (dir / "models") + "/1 $out/; fi\n"
              "exit 0\n");
  SfmOptions options = QuietOptions();
  options.colmap_binary = dir / "fake_colmap";
  const SfmResult result = RunSfm(dir / "images", dir / "ws", options);
  EXPECT_EQ(result.num_models, 2);
  EXPECT_EQ(result.model_path, dir / "ws/sfm/sparse/1");
  EXPECT_EQ(result.registered_images, (std::vector<std::string>{"img0.png", "img1.png", "img2.png", "img4.png"}));
  EXPECT_EQ(result.dropped_images, (std::vector<std::string>{"img3.png"}));
  ASSERT_EQ(result.timings.size(), 4u);
  EXPECT_EQ(result.timings[1].step, "exhaustive_matcher");
  EXPECT_THAT(ReadFile(dir / "ws/sfm/logs/04_image_undistorter.log"),
              HasSubstr("--input_path " + (dir / "ws/sfm/sparse/1")));
  EXPECT_THAT(FormatSfmResult(result), HasSubstr("1 image(s) dropped: img3.png"));
  EXPECT_EQ(result.matcher.matcher, "exhaustive");
  EXPECT_EQ(result.matcher.reason, "auto: 5 images, at most 150 match every pair");
  // Sequential matching when asked for.
  options.matcher = "sequential";
  const SfmResult sequential = RunSfm(dir / "images", dir / "ws", options);
  EXPECT_EQ(sequential.timings[1].step, "sequential_matcher");
  EXPECT_THAT(ReadFile(dir / "ws/sfm/logs/02_sequential_matcher.log"), HasSubstr("--SequentialMatching.overlap 10"));
}

TEST(ColmapRunnerTest, AutoMatcherIsExhaustiveForSmallSetsThenSpatialWithGpsElseVocabTree) {
  SfmOptions options;
  options.exhaustive_max_images = 100;
  EXPECT_EQ(ChooseMatcher(options, 100, 0, 0).matcher, "exhaustive");
  EXPECT_EQ(ChooseMatcher(options, 100, 100, 5000).matcher, "exhaustive");
  EXPECT_EQ(ChooseMatcher(options, 101, 0, 0).matcher, "vocab_tree");
  EXPECT_EQ(ChooseMatcher(options, 101, 0, 0).reason, "auto: 101 images, more than 100");
  const MatcherChoice spatial = ChooseMatcher(options, 101, 101, 250);
  EXPECT_EQ(spatial.matcher, "spatial");
  EXPECT_EQ(spatial.reason, "auto: 101 images, more than 100, every one with GPS, spread over 250 m");
  // Some without GPS: they would get no pairs.
  EXPECT_EQ(ChooseMatcher(options, 101, 100, 250).matcher, "vocab_tree");
  EXPECT_THAT(ChooseMatcher(options, 101, 100, 250).reason, HasSubstr("1 without GPS"));
  // GPS too close together to tell neighbours apart.
  EXPECT_EQ(ChooseMatcher(options, 101, 101, kAutoSpatialMinSpreadMetres - 1).matcher, "vocab_tree");
  EXPECT_THAT(ChooseMatcher(options, 101, 101, 12).reason, HasSubstr("GPS spread over only 12 m"));
  // An explicit choice stands, whatever the count.
  for (const char* matcher : {"exhaustive", "sequential", "vocab_tree"}) {
    options.matcher = matcher;
    EXPECT_EQ(ChooseMatcher(options, 5000, 5000, 1e4).matcher, matcher);
    EXPECT_EQ(ChooseMatcher(options, 5000, 5000, 1e4).reason, "asked for");
  }
  options.matcher = "spatial";
  EXPECT_EQ(ChooseMatcher(options, 10, 10, 1).matcher, "spatial");
  EXPECT_THAT(ChooseMatcher(options, 10, 7, 1).reason, HasSubstr("7 of 10 images have GPS (the others get no pairs)"));
  EXPECT_THAT([&] { ChooseMatcher(options, 10, 0, 0); },
              ThrowsMessage<Error>(HasSubstr("--matcher spatial: none of the 10 images has a GPS position")));
}

TEST(ColmapRunnerTest, ExifGpsIsWhatColmapReadsIntoTheDatabase) {
  test::TempDir dir;
  CreateDirectories(dir / "images");
  RgbImage image(64, 48);
  for (int y = 0; y < 48; ++y)
    for (int x = 0; x < 64; ++x)
      for (int c = 0; c < 3; ++c) image.at(y, x, c) = static_cast<uint8_t>((x * 37 + y * 91 + c * 53) % 251);
  WriteImage(dir / "plain.jpg", image);
  const std::string plain = ReadFile(dir / "plain.jpg");
  const GpsPosition paris{48.858370, 2.294481, 35.25}, sydney{-33.856784, 151.215297, -2.5};
  WriteTextFileAtomic(dir / "images/a.jpg", AddExifGps(plain, paris));
  WriteTextFileAtomic(dir / "images/b.jpg", AddExifGps(plain, sydney));
  WriteTextFileAtomic(dir / "images/c.jpg", plain);
  EXPECT_THAT([&] { AddExifGps(AddExifGps(plain, paris), paris); }, ThrowsMessage<Error>(HasSubstr("already has")));
  EXPECT_THAT([&] { AddExifGps("GIF89a", paris); }, ThrowsMessage<Error>(HasSubstr("not a JPEG")));
  EXPECT_THAT([&] { AddExifGps(plain, {91, 0, 0}); }, ThrowsMessage<Error>(HasSubstr("latitude 91")));
  // The decoder still reads the file.
  EXPECT_EQ(ReadImage(dir / "images/a.jpg").width(), 64);

  const std::string database = dir / "database.db";
  RunColmapStep(FindColmapBinary(), "feature_extractor",
                {"--log_to_stderr", "1", "--database_path", database, "--image_path", dir / "images",
                 "--SiftExtraction.use_gpu", "0", "--SiftExtraction.num_threads", "1"},
                dir / "extract.log");
  const std::vector<DatabaseImage> images = ReadDatabaseImages(database);
  ASSERT_EQ(images.size(), 3u);
  std::map<std::string, DatabaseImage> by_name;
  for (const DatabaseImage& entry : images) by_name[entry.name] = entry;
  // colmap (through FreeImage) reads seconds of arc to 1/100: 3e-6 degrees, 0.3 m.
  for (const auto& [name, gps] : {std::pair<std::string, GpsPosition>{"a.jpg", paris}, {"b.jpg", sydney}}) {
    ASSERT_TRUE(by_name[name].has_gps) << name;
    EXPECT_NEAR(by_name[name].gps.latitude_deg, gps.latitude_deg, 3e-6) << name;
    EXPECT_NEAR(by_name[name].gps.longitude_deg, gps.longitude_deg, 3e-6) << name;
    // colmap 3.8 ignores GPSAltitudeRef: 2.5 m below sea level reads as 2.5 m above (the spatial matcher
    // ignores altitude by default, and so does ours).
    EXPECT_NEAR(by_name[name].gps.altitude_m, std::abs(gps.altitude_m), 1e-3) << name;
    EXPECT_LT(GpsHorizontalDistance(by_name[name].gps, gps), 0.5) << name;
  }
  EXPECT_FALSE(by_name["c.jpg"].has_gps);

  // Local metres and back.
  const GpsPosition moved = GpsFromLocal(paris, Eigen::Vector3d(300, -400, 10));
  EXPECT_NEAR(GpsHorizontalDistance(paris, moved), 500.0, 0.01);
  EXPECT_NEAR(moved.altitude_m, 45.25, 1e-9);
  EXPECT_LT(moved.latitude_deg, paris.latitude_deg);
  EXPECT_GT(moved.longitude_deg, paris.longitude_deg);
}

// Middlebury *_par.txt: name, K (row-major), R (row-major), t; world to camera.
std::map<std::string, Eigen::Vector3d> ReadMiddleburyCenters(const std::string& path) {
  std::istringstream in(ReadFile(path));
  int count = 0;
  in >> count;
  std::map<std::string, Eigen::Vector3d> centers;
  for (int i = 0; i < count; ++i) {
    std::string name;
    double v[21];
    in >> name;
    for (double& x : v) in >> x;
    Eigen::Matrix3d R;
    R << v[9], v[10], v[11], v[12], v[13], v[14], v[15], v[16], v[17];
    centers[name] = -R.transpose() * Eigen::Vector3d(v[18], v[19], v[20]);
  }
  return centers;
}

TEST(ColmapSfmTest, TempleSparseRingRegistersAndMatchesExactCameras) {
  const std::string data = test::SharedDataDir();
  if (data.empty() || !fs::is_directory(data + "/templeSparseRing")) {
    GTEST_SKIP() << "../shared/data/templeSparseRing is absent (see ../shared/data/README.md); skipping the SfM test";
  }
  const std::string images = data + "/templeSparseRing";
  test::TempDir dir;
  const SfmResult result = RunSfm(images, dir / "ws", SfmOptions());
  std::cout << FormatSfmResult(result);
  EXPECT_EQ(result.input_images.size(), 16u);
  EXPECT_GE(result.registered_images.size(), 13u);

  // Camera centres against the exact Middlebury cameras after a robust similarity alignment.
  const std::map<std::string, Eigen::Vector3d> exact = ReadMiddleburyCenters(images + "/templeSR_par.txt");
  const Reconstruction model = ReadSparseModel(result.model_path);
  std::vector<Eigen::Vector3d> source, target;
  for (const Image& image : model.images) {
    ASSERT_EQ(exact.count(image.name), 1u) << image.name;
    source.push_back(image.pose.center());
    target.push_back(exact.at(image.name));
  }
  double diameter = 0.0;
  for (const auto& a : exact)
    for (const auto& b : exact) diameter = std::max(diameter, (a.second - b.second).norm());
  const AlignmentResult alignment = AlignSimilarity(source, target);
  std::vector<double> sorted = alignment.residuals;
  std::sort(sorted.begin(), sorted.end());
  double mean = 0.0;
  for (double e : sorted) mean += e / sorted.size();
  std::cout << "templeSparseRing: ring diameter " << diameter << " m, camera centre error after alignment: mean "
            << mean * 1000 << " mm, median " << sorted[sorted.size() / 2] * 1000 << " mm, max " << sorted.back() * 1000
            << " mm (" << 100 * sorted.back() / diameter << "% of the diameter)" << std::endl;
  // Every registered centre within 1% of the ring's diameter.
  EXPECT_LT(sorted.back(), 0.01 * diameter);
  // The shared camera's intrinsics against the exact K (fx 1520.4, fy 1525.9, cx 302.32, cy 246.87): the
  // focal length is recovered; the principal point is held at the image centre (SfmOptions::
  // refine_principal_point is off, as in COLMAP).
  ASSERT_EQ(model.cameras.size(), 1u);
  const Camera& camera = model.cameras.begin()->second;
  std::cout << "templeSparseRing camera: " << camera.ToString() << std::endl;
  EXPECT_NEAR(camera.fx(), 1523.0, 0.03 * 1523.0) << camera.ToString();
  EXPECT_EQ(camera.cx(), 320.0) << camera.ToString();
  EXPECT_EQ(camera.cy(), 240.0) << camera.ToString();

  // colmap's own files, read field by field against colmap's text conversion of the same model.
  CreateDirectories(dir / "txt");
  const test::CommandResult convert = test::RunCommand("colmap model_converter --input_path " + result.model_path +
                                                       " --output_path " + (dir / "txt") + " --output_type TXT");
  ASSERT_EQ(convert.exit_code, 0) << convert.output;
  testing::ExpectModelsNear(model, ReadSparseModel(dir / "txt"), 1e-12, "colmap bin vs colmap txt");

  // The dense workspace: undistorted PINHOLE model of the same images, and colmap's stereo config files.
  const Reconstruction dense = ReadSparseModel(dir / "ws/sparse");
  EXPECT_EQ(dense.images.size(), model.images.size());
  for (const auto& [id, camera] : dense.cameras) EXPECT_EQ(camera.model(), CameraModelId::kPinhole);
  EXPECT_EQ(ListImages(dir / "ws/images").size(), model.images.size());
  EXPECT_EQ(ReadPatchMatchConfig(dir / "ws/stereo/patch-match.cfg").size(), model.images.size());
  EXPECT_EQ(ReadFusionConfig(dir / "ws/stereo/fusion.cfg").size(), model.images.size());
}

}  // namespace
}  // namespace colmap
}  // namespace mvs2
