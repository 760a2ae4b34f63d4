#include "pipelines/pipeline/report.h"

#include <filesystem>
#include <regex>

#include <gtest/gtest.h>

#include "colmap_plugin/dense_io.h"
#include "colmap_plugin/sparse_model.h"
#include "core/file_io.h"
#include "pipelines/stereo_fusion/stereo_fusion.h"
#include "pipelines/synth/render.h"
#include "pipelines/synth/workspace.h"
#include "pipelines/synth/writer.h"
#include "tests/test_util.h"

namespace fs = std::filesystem;

namespace mvs2 {
namespace report {
namespace {

int CountOccurrences(const std::string& text, const std::string& what) {
  int count = 0;
  for (size_t pos = text.find(what); pos != std::string::npos; pos = text.find(what, pos + what.size())) ++count;
  return count;
}

TEST(Report, DepthColourMapRunsFromBlueToRedAndLeavesInvalidBlack) {
  DepthMap depth(3, 1);
  depth.at(0, 0) = 1.0f;
  depth.at(0, 1) = 0.0f;  // invalid
  depth.at(0, 2) = 5.0f;
  const RgbImage colors = ColorizeDepth(depth, 1.0, 5.0);
  ASSERT_EQ(colors.width(), 3);
  // TURBO starts dark blue/purple (blue dominant) and ends dark red (red dominant).
  EXPECT_GT(colors.at(0, 0, 2), colors.at(0, 0, 0));
  EXPECT_GT(colors.at(0, 2, 0), colors.at(0, 2, 2));
  for (int ch = 0; ch < 3; ++ch) EXPECT_EQ(colors.at(0, 1, ch), 0);
}

TEST(Report, ConfidenceAndOcclusionMapsAreDistinguishable) {
  DepthMap values(2, 1);
  values.at(0, 0) = 0.0f;
  values.at(0, 1) = 1.0f;
  const RgbImage confidence = ColorizeConfidence(values);
  const RgbImage occlusion = ColorizeOcclusion(values);
  auto brightness = [](const RgbImage& image, int col) {
    return int(image.at(0, col, 0)) + image.at(0, col, 1) + image.at(0, col, 2);
  };
  EXPECT_GT(brightness(confidence, 1), brightness(confidence, 0) + 200);
  EXPECT_GT(brightness(occlusion, 1), brightness(occlusion, 0) + 200);
}

TEST(Report, SplattingKeepsTheNearestPointPerPixel) {
  const Camera camera = Camera::Pinhole(20, 10, 10, 10, 10, 5);
  const Pose pose;  // camera at the origin looking along +Z
  std::vector<FusedPoint> points(3);
  points[0].xyz = Eigen::Vector3f(0, 0, 4);  // far, red
  points[0].rgb << 255, 0, 0;
  points[1].xyz = Eigen::Vector3f(0, 0, 2);  // near, same pixel, green
  points[1].rgb << 0, 255, 0;
  points[2].xyz = Eigen::Vector3f(0, 0, -2);  // behind the camera, blue
  points[2].rgb << 0, 0, 255;
  SplatOptions options;
  options.radius = 1;
  const RgbImage image = SplatPoints(points, camera, pose, options);
  // The projection of (0, 0, z) is (10, 5): pixel column 10, row 5, and its 3x3 neighbourhood.
  for (int r = 4; r <= 6; ++r) {
    for (int c = 9; c <= 11; ++c) {
      EXPECT_EQ(image.at(r, c, 1), 255) << r << "," << c;
      EXPECT_EQ(image.at(r, c, 0), 0) << r << "," << c;
    }
  }
  EXPECT_EQ(image.at(0, 0, 0), options.background[0]);
  EXPECT_EQ(image.at(2, 10, 2), options.background[2]);  // outside the splat: the point behind is not drawn
  // In reverse order the result is the same: a z-buffer, not painter's order.
  std::swap(points[0], points[1]);
  const RgbImage swapped = SplatPoints(points, camera, pose, options);
  EXPECT_EQ(swapped.data(), image.data());
}

class ReportWorkspaceTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new test::TempDir();
    synth::SynthOptions options;
    options.num_views = 5;
    options.width = 96;
    options.height = 72;
    options.supersample = 1;
    options.num_sparse_points = 800;
    options.num_gt_points = 2000;
    options.occlusion_neighbors = 0;
    options.num_threads = 2;
    options.verbose = false;
    synth::WriteSynthScene(synth::RenderScene(options), *dir_ / "scene");
    const std::string ws = *dir_ / "ws";
    MakeWorkspaceFromSynth(*dir_ / "scene", ws);
    // Confidence and occlusion maps for every view but the last, so a missing map is shown as missing.
    const colmap::Reconstruction model = colmap::ReadSparseModel(ws + "/sparse");
    for (size_t i = 0; i + 1 < model.images.size(); ++i) {
      const std::string& name = model.images[i].name;
      const DepthMap depth = colmap::ReadDepthMap(colmap::MapPath(ws, name, colmap::MapKind::kDepth));
      DepthMap confidence(depth.width(), depth.height()), occlusion(depth.width(), depth.height());
      for (int r = 0; r < depth.height(); ++r) {
        for (int c = 0; c < depth.width(); ++c) {
          confidence.at(r, c) = float(c) / depth.width();
          occlusion.at(r, c) = r < depth.height() / 4 ? 1.0f : 0.0f;
        }
      }
      CreateDirectories(ws + "/stereo/confidence_maps");
      CreateDirectories(ws + "/stereo/occlusion_maps");
      colmap::WriteDepthMap(ws + "/stereo/confidence_maps/" + name + ".bin", confidence);
      colmap::WriteDepthMap(ws + "/stereo/occlusion_maps/" + name + ".bin", occlusion);
    }
    StereoFusionOptions fusion;
    fusion.workspace_path = ws;
    fusion.fusion.num_threads = 2;
    RunStereoFusion(fusion);

    ReportInput input;
    input.workspace_path = ws;
    input.image_path = *dir_ / "scene/images";
    input.num_input_images = 6;
    input.dropped_images = {"noise.png"};
    input.warnings = {"skipped 1 non-image file: notes.txt"};
    input.stages = {{"depth", "ran", 12.5, "5 depth maps"}, {"fusion", "skipped (done before)", 1.0, "points"}};
    input.total_seconds = 13.5;
    summary_ = new ReportSummary(WriteReport(*dir_ / "report.html", input));
    html_ = new std::string(ReadFile(*dir_ / "report.html"));
  }
  static void TearDownTestSuite() {
    delete html_;
    delete summary_;
    delete dir_;
  }

  static test::TempDir* dir_;
  static ReportSummary* summary_;
  static std::string* html_;
};
test::TempDir* ReportWorkspaceTest::dir_ = nullptr;
ReportSummary* ReportWorkspaceTest::summary_ = nullptr;
std::string* ReportWorkspaceTest::html_ = nullptr;

TEST_F(ReportWorkspaceTest, PageEmbedsEveryViewAndBothPreviews) {
  EXPECT_EQ(summary_->num_views, 5);
  EXPECT_EQ(summary_->num_depth_maps, 5);
  EXPECT_GT(summary_->num_points, 1000u);
  EXPECT_EQ(CountOccurrences(*html_, "<tr class=\"view\""), 5);
  // 5 photos + 5 depth + 4 confidence + 4 occlusion + 2 previews, all inline.
  EXPECT_EQ(CountOccurrences(*html_, "src=\"data:image/png;base64,"), 20);
  EXPECT_EQ(CountOccurrences(*html_, "class=\"preview preview"), 2);
  EXPECT_EQ(CountOccurrences(*html_, "no confidence map"), 1);
  EXPECT_EQ(CountOccurrences(*html_, "no occlusion map"), 1);
  // Self-contained: no external resource of any kind.
  EXPECT_EQ(html_->find("src=\"http"), std::string::npos);
  EXPECT_EQ(html_->find("href="), std::string::npos);
  EXPECT_NE(html_->find("noise.png"), std::string::npos);
  EXPECT_NE(html_->find("notes.txt"), std::string::npos);
  EXPECT_NE(html_->find("12.5 s"), std::string::npos);
}

TEST_F(ReportWorkspaceTest, PreviewsShowTheCloud) {
  // Render the previews again and check that the cloud covers a fair part of each (it is framed, not a speck
  // in a corner, and not behind the camera).
  const std::string ws = *dir_ / "ws";
  const std::vector<FusedPoint> points = colmap::ReadFusedPly(ws + "/fused.ply");
  const ViewSet views = colmap::ToViewSet(colmap::ReadSparseModel(ws + "/sparse"));
  const std::vector<PreviewCamera> cameras = PreviewCameras(points, views, 160, 120);
  ASSERT_EQ(cameras.size(), 2u);
  for (const PreviewCamera& camera : cameras) {
    SplatOptions options;
    const RgbImage image = SplatPoints(points, camera.camera, camera.pose, options);
    int covered = 0;
    for (int r = 0; r < image.height(); ++r)
      for (int c = 0; c < image.width(); ++c)
        covered += (image.at(r, c, 0) != options.background[0] || image.at(r, c, 1) != options.background[1] ||
                    image.at(r, c, 2) != options.background[2]);
    EXPECT_GT(covered, image.width() * image.height() / 5) << camera.label;
  }
}

TEST_F(ReportWorkspaceTest, LoadsInHeadlessChromiumWithEveryImageDecoded) {
  std::string chromium;
  for (const char* name : {"chromium", "chromium-browser", "google-chrome"}) {
    if (test::RunCommand(std::string("command -v ") + name + " >/dev/null 2>&1").exit_code == 0) {
      chromium = name;
      break;
    }
  }
  if (chromium.empty()) {
    GTEST_SKIP() << "chromium is not installed (scripts/install_deps.sh installs it); the report was not loaded in "
                    "a browser";
  }
  const std::string profile = *dir_ / "chromium-profile";
  const test::CommandResult result = test::RunCommand(
      chromium + " --headless --no-sandbox --disable-gpu --user-data-dir=" + profile +
      " --enable-logging=stderr --v=0 --virtual-time-budget=10000 --dump-dom file://" + (*dir_ / "report.html") +
      " 2>" + (*dir_ / "chromium.log"));
  ASSERT_EQ(result.exit_code, 0) << result.output << ReadFile(*dir_ / "chromium.log");
  // The DOM after load: the page's own check counted every image as decoded.
  std::smatch match;
  ASSERT_TRUE(std::regex_search(result.output, match, std::regex("data-images-loaded=\"(\\d+)/(\\d+)\"")))
      << result.output.substr(0, 2000);
  EXPECT_EQ(match[1].str(), "20");
  EXPECT_EQ(match[2].str(), "20");
  EXPECT_EQ(CountOccurrences(result.output, "<tr class=\"view\""), 5);
  // No JavaScript errors or failed loads reported on the console.
  const std::string log = ReadFile(*dir_ / "chromium.log");
  EXPECT_EQ(log.find("Uncaught"), std::string::npos) << log;
  EXPECT_EQ(log.find("Failed to load"), std::string::npos) << log;
  EXPECT_EQ(log.find("ERR_"), std::string::npos) << log;
}

}  // namespace
}  // namespace report
}  // namespace mvs2
