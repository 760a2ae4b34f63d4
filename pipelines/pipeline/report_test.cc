#include "pipelines/pipeline/report.h"

#include <filesystem>
#include <regex>
#include <sstream>

#include <Eigen/Geometry>

#include <gtest/gtest.h>

#include "colmap_plugin/dense_io.h"
#include "colmap_plugin/ply_io.h"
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

    // A small mesh beside the cloud, as poisson_mesher leaves meshed-poisson.ply: a 20 x 20 grid of quads over
    // the cloud's box at its mean height, so the viewer embeds and can show a mesh.
    {
      const std::vector<FusedPoint> cloud = colmap::ReadFusedPly(ws + "/fused.ply");
      Eigen::AlignedBox3f box;
      for (const FusedPoint& p : cloud) box.extend(p.xyz);
      std::ostringstream ply;
      const int n = 20;
      ply << "ply\nformat ascii 1.0\nelement vertex " << (n + 1) * (n + 1)
          << "\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nproperty uchar green\n"
             "property uchar blue\nelement face "
          << n * n << "\nproperty list uchar int vertex_indices\nend_header\n";
      for (int i = 0; i <= n; ++i) {
        for (int j = 0; j <= n; ++j) {
          const Eigen::Vector3f p = box.min() + box.sizes().cwiseProduct(Eigen::Vector3f(i / float(n), j / float(n), 0.5f));
          ply << p.x() << " " << p.y() << " " << p.z() << " 200 " << 10 * i << " " << 10 * j << "\n";
        }
      }
      for (int i = 0; i < n; ++i) {
        for (int j = 0; j < n; ++j) {
          const int v = i * (n + 1) + j;
          ply << "4 " << v << " " << v + 1 << " " << v + n + 2 << " " << v + n + 1 << "\n";
        }
      }
      WriteTextFileAtomic(ws + "/meshed-poisson.ply", ply.str());
    }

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

TEST_F(ReportWorkspaceTest, EmbedsTheInteractiveViewWithItsDataAndCredits) {
  EXPECT_EQ(summary_->viewer.points_total, summary_->num_points);
  EXPECT_EQ(summary_->viewer.points_shown, summary_->num_points);  // under the cap: all of them
  EXPECT_EQ(summary_->viewer.triangles_total, 800u);                // 400 quads split in two
  EXPECT_EQ(summary_->viewer.triangles_shown, 800u);
  EXPECT_EQ(CountOccurrences(*html_, "id=\"mvs2-viewer-cloud\""), 1);
  EXPECT_EQ(CountOccurrences(*html_, "id=\"mvs2-viewer-mesh\""), 1);
  EXPECT_EQ(CountOccurrences(*html_, "<script type=\"importmap\">"), 1);
  EXPECT_NE(html_->find("three.js 0."), std::string::npos);
  EXPECT_NE(html_->find("Permission is hereby granted"), std::string::npos);  // the MIT licence text
  EXPECT_NE(html_->find("id=\"viewer-show-mesh\""), std::string::npos);
  // The fixed renderings stay, as the fallback.
  EXPECT_EQ(CountOccurrences(*html_, "class=\"preview preview"), 2);
}

TEST(ReportViewer, RandomSubsetIsSortedDistinctAndRepeatable) {
  const std::vector<size_t> a = RandomSubset(1000, 100, 7), b = RandomSubset(1000, 100, 7);
  const std::vector<size_t> c = RandomSubset(1000, 100, 8);
  ASSERT_EQ(a.size(), 100u);
  EXPECT_EQ(a, b);
  EXPECT_NE(a, c);
  EXPECT_TRUE(std::is_sorted(a.begin(), a.end()));
  EXPECT_EQ(std::adjacent_find(a.begin(), a.end()), a.end());
  EXPECT_LT(a.back(), 1000u);
  // Spread over the range, not the first 100.
  EXPECT_GT(a.back(), 500u);
  EXPECT_EQ(RandomSubset(5, 10, 1), (std::vector<size_t>{0, 1, 2, 3, 4}));
}

TEST(ReportViewer, CapsThePointsAndSaysSoOnThePage) {
  std::vector<FusedPoint> points(1000);
  for (size_t i = 0; i < points.size(); ++i) points[i].xyz = Eigen::Vector3f(i, 0, 1);
  ViewerInput input;
  input.points = &points;
  ViewerOptions options;
  options.max_points = 300;
  ViewerSummary summary;
  const std::string html = ViewerHtml(input, options, &summary);
  EXPECT_EQ(summary.points_shown, 300u);
  EXPECT_EQ(summary.points_total, 1000u);
  EXPECT_EQ(summary.data_bytes, 300u * 13);  // 6 position + 3 colour + 3 normal + 1 view count bytes each
  EXPECT_NE(html.find("300 of the 1,000 fused points"), std::string::npos) << html.substr(0, 600);
  EXPECT_NE(html.find("at most 300"), std::string::npos);
}

TEST(ReportViewer, SimplifiedMeshFitsTheCapAndKeepsItsShape) {
  // A 200 x 200 grid of the unit square: 80,000 triangles.
  colmap::PlyMesh mesh;
  const int n = 200;
  for (int i = 0; i <= n; ++i)
    for (int j = 0; j <= n; ++j) mesh.vertices.emplace_back(i / float(n), j / float(n), 0.f);
  mesh.colors.assign(mesh.vertices.size(), {10, 20, 30});
  for (int i = 0; i < n; ++i) {
    for (int j = 0; j < n; ++j) {
      const uint32_t v = i * (n + 1) + j;
      mesh.triangles.push_back({v, v + 1, v + n + 2});
      mesh.triangles.push_back({v, v + n + 2, v + n + 1});
    }
  }
  const colmap::PlyMesh small = SimplifyMesh(mesh, 5000);
  EXPECT_LE(small.triangles.size(), 5000u);
  EXPECT_GT(small.triangles.size(), 1000u);  // not collapsed to nothing
  Eigen::AlignedBox3f box;
  double area = 0;
  for (const auto& t : small.triangles) {
    for (const uint32_t v : t) {
      ASSERT_LT(v, small.vertices.size());
      box.extend(small.vertices[v]);
    }
    area += 0.5 * (small.vertices[t[1]] - small.vertices[t[0]]).cross(small.vertices[t[2]] - small.vertices[t[0]]).norm();
  }
  // Still the unit square: its extent and (nearly) its area, and the colours kept.
  EXPECT_NEAR(box.sizes().x(), 1.0, 0.05);
  EXPECT_NEAR(box.sizes().y(), 1.0, 0.05);
  EXPECT_NEAR(area, 1.0, 0.1);
  EXPECT_EQ(small.colors[0][2], 30);
  // A mesh under the cap is left alone.
  EXPECT_EQ(SimplifyMesh(mesh, 100000).triangles.size(), mesh.triangles.size());
}

TEST(ReportViewer, JsonStringsCannotEndTheirScriptElement) {
  EXPECT_EQ(JsonString("a\"b\\c"), "\"a\\\"b\\\\c\"");
  EXPECT_EQ(JsonString("</script><b>"), "\"\\u003c/script>\\u003cb>\"");
  EXPECT_EQ(JsonString(std::string("x\ny")), "\"x\\u000ay\"");
}

// Where a program is on PATH, or "" when it is not.
std::string FindProgram(const std::vector<std::string>& names) {
  for (const std::string& name : names) {
    const test::CommandResult found = test::RunCommand("command -v " + name + " 2>/dev/null");
    if (found.exit_code == 0 && !found.output.empty()) return name;
  }
  return "";
}

// The fraction of pixels of `a` more than `tolerance` (any channel) from `b`, or from the colour `rgb` when b
// is null.
double FractionDifferent(const RgbImage& a, const RgbImage* b, std::array<int, 3> rgb, int tolerance) {
  size_t different = 0;
  for (int r = 0; r < a.height(); ++r) {
    for (int c = 0; c < a.width(); ++c) {
      bool d = false;
      for (int k = 0; k < 3; ++k) {
        const int other = b != nullptr ? b->at(r, c, k) : rgb[k];
        d = d || std::abs(int(a.at(r, c, k)) - other) > tolerance;
      }
      different += d;
    }
  }
  return double(different) / std::max(1, a.width() * a.height());
}

// The report opened in headless Chromium with software WebGL (SwiftShader), driven over the DevTools protocol
// by viewer/check_viewer.js: the viewer draws the points, a scripted orbit changes the picture, a click on a
// camera shows its photo and depth map, the mesh can be shown, no request leaves the page and the console stays
// free of errors. scripts/test.sh sets MVS2_REQUIRE_BROWSER=1, so a missing browser fails there instead of
// skipping.
TEST_F(ReportWorkspaceTest, ViewerRendersOrbitsAndShowsACameraInHeadlessChromium) {
  const std::string chromium = FindProgram({"chromium", "chromium-browser", "google-chrome"});
  const std::string node = FindProgram({"node", "nodejs"});
  if (chromium.empty() || node.empty()) {
    const std::string why = "needs chromium and node (scripts/install_deps.sh installs them)";
    const char* require = std::getenv("MVS2_REQUIRE_BROWSER");
    if (require != nullptr && std::string(require) == "1") FAIL() << why;
    GTEST_SKIP() << why;
  }
  const std::string out = *dir_ / "viewer-check";
  const test::CommandResult run = test::RunCommand(
      node + " " + test::SourceDir() + "/pipelines/pipeline/viewer/check_viewer.js --chromium " + chromium +
      " --page " + (*dir_ / "report.html") + " --out " + out + " --timeout_s 120 2>&1");
  ASSERT_EQ(run.exit_code, 0) << run.output;
  const std::string result = ReadFile(out + "/result.json");
  ASSERT_NE(result.find("\"state\": \"ready\""), std::string::npos) << result;

  // Nothing but the page itself and the data: URLs of its own modules.
  const size_t begin = result.find("\"requests\": ["), end = result.find(']', begin);
  ASSERT_NE(begin, std::string::npos) << result;
  const std::string requests = result.substr(begin, end - begin);
  const std::regex url("\"([a-z]+):[^\"]*\"");
  int count = 0;
  for (auto it = std::sregex_iterator(requests.begin(), requests.end(), url); it != std::sregex_iterator(); ++it) {
    const std::string scheme = (*it)[1].str();
    EXPECT_TRUE(scheme == "file" || scheme == "data") << "the page requested " << it->str();
    if (scheme == "file") {
      EXPECT_NE(it->str().find("report.html"), std::string::npos) << it->str();
    }
    ++count;
  }
  EXPECT_GE(count, 1);
  EXPECT_NE(result.find("\"exceptions\": []"), std::string::npos) << result;
  EXPECT_EQ(result.find("\"type\": \"error\""), std::string::npos) << result;
  EXPECT_EQ(result.find("\"type\": \"log.error\""), std::string::npos) << result;

  // The points are drawn, the orbit moved them, and the mesh looks different again.
  const RgbImage before = colmap::ReadImage(out + "/before.png");
  const RgbImage after = colmap::ReadImage(out + "/after.png");
  ASSERT_GT(before.width(), 300);
  ASSERT_EQ(after.width(), before.width());
  const std::array<int, 3> background = {0x20, 0x20, 0x24};
  EXPECT_GT(FractionDifferent(before, nullptr, background, 8), 0.02);
  EXPECT_GT(FractionDifferent(after, nullptr, background, 8), 0.02);
  EXPECT_GT(FractionDifferent(after, &before, background, 16), 0.02);
  ASSERT_NE(result.find("\"mesh_shown\": true"), std::string::npos) << result;
  const RgbImage mesh = colmap::ReadImage(out + "/mesh.png");
  EXPECT_GT(FractionDifferent(mesh, nullptr, background, 8), 0.02);
  EXPECT_GT(FractionDifferent(mesh, &after, background, 16), 0.02);

  // The camera click: the panel names a camera and shows its photo and depth map, decoded.
  std::smatch click;
  ASSERT_TRUE(std::regex_search(result, click,
                                std::regex("\"camera_click\": \\{\\s*\"name\": \"([^\"]+)\",\\s*\"images\": (\\d+),"
                                           "\\s*\"decoded\": (\\d+)")))
      << result;
  EXPECT_EQ(click[2].str(), "2");
  EXPECT_EQ(click[3].str(), "2");
}

}  // namespace
}  // namespace report
}  // namespace mvs2
