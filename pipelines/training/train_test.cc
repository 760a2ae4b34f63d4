// Training data from COLMAP workspaces and the `mvs2 train` command: sampling, the text model without points
// (mary_rose's layout), bad input, an end-to-end run that resumes, and the SIGTERM save.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <memory>

#include <gtest/gtest.h>

#include "colmap_plugin/sparse_model.h"
#include "core/error.h"
#include "core/file_io.h"
#include "network/depth_inference.h"
#include "pipelines/synth/render.h"
#include "pipelines/synth/writer.h"
#include "pipelines/training/train_data.h"
#include "pipelines/training/training_report.h"
#include "tests/test_util.h"

namespace fs = std::filesystem;

namespace mvs2 {
namespace train {
namespace {

std::string Mvs2() { return test::BuildPath("pipelines/mvs2"); }

class TrainTest : public ::testing::Test {
 protected:
  // One tiny rendered ring of 8 views, shared by the tests of this suite.
  static void SetUpTestSuite() {
    dir_ = new test::TempDir();
    synth::SynthOptions o;
    o.num_views = 8;
    o.width = 128;
    o.height = 96;
    o.supersample = 1;
    o.num_gt_points = 2000;
    o.num_sparse_points = 1500;
    o.seed = 7;
    o.num_threads = 2;
    o.verbose = false;
    synth::WriteSynthScene(synth::RenderScene(o), Workspace());
  }
  static void TearDownTestSuite() {
    delete dir_;
    dir_ = nullptr;
  }
  static std::string Workspace() { return *dir_ / "synth"; }

  static TrainDataOptions SmallOptions() {
    TrainDataOptions o;
    o.crop_width = 64;
    o.crop_height = 48;
    o.min_scale = 0.6;
    o.validation_max_size = 64;
    o.seed = 3;
    return o;
  }

  static test::TempDir* dir_;
};

test::TempDir* TrainTest::dir_ = nullptr;

bool SameGroup(const network::TrainingGroup& a, const network::TrainingGroup& b) {
  if (a.views.size() != b.views.size()) return false;
  for (size_t k = 0; k < a.views.size(); ++k) {
    if (a.views[k].name != b.views[k].name || a.views[k].camera != b.views[k].camera ||
        a.views[k].image.data() != b.views[k].image.data())
      return false;
  }
  return true;
}

TEST_F(TrainTest, SamplesAreCropsOfNeighbouringViewsAndDeterministic) {
  const TrainData data({Workspace()}, SmallOptions());
  ASSERT_EQ(data.workspaces().size(), 1u);
  const WorkspaceSummary& w = data.workspaces()[0];
  EXPECT_EQ(w.num_views, 8);
  EXPECT_EQ(w.num_references, 8);
  EXPECT_GT(w.num_points, 0);
  EXPECT_TRUE(w.has_ground_truth);
  EXPECT_EQ(w.depth_range_source, "sparse points");
  EXPECT_EQ(w.neighbor_source, "sparse points");
  EXPECT_EQ(data.num_references(), 8);

  const network::TrainingGroup group = data.Sample(5);
  ASSERT_EQ(group.views.size(), 3u);
  EXPECT_NO_THROW(group.Check("sample"));
  const ViewSet& views = data.views(0);
  const int ref = views.IndexOf(group.views[0].name);
  for (size_t k = 1; k < 3; ++k) {
    const int src = views.IndexOf(group.views[k].name);
    const auto& n = views[ref].neighbors;
    const auto pos = std::find(n.begin(), n.end(), src);
    ASSERT_NE(pos, n.end()) << group.views[k].name << " is not a neighbour of " << group.views[0].name;
    EXPECT_LT(pos - n.begin(), SmallOptions().neighbor_pool);
  }
  for (const auto& v : group.views) {
    EXPECT_EQ(v.image.width(), 64);
    EXPECT_EQ(v.image.height(), 48);
    EXPECT_EQ(v.camera.width(), 64);
    // Focal lengths scale with the image (scale >= 0.6 of the 128-pixel cache) and the crop keeps them.
    EXPECT_GE(v.camera.fx(), 0.6 * views[0].camera.fx() - 1e-6);
    EXPECT_LE(v.camera.fx(), 1.0 * views[0].camera.fx() + 1e-6);
    for (float value : v.image.data()) ASSERT_TRUE(value >= 0.0f && value <= 1.0f);
  }
  // Deterministic in (seed, iteration), across instances too.
  EXPECT_TRUE(SameGroup(group, data.Sample(5)));
  EXPECT_FALSE(SameGroup(group, data.Sample(6)));
  const TrainData again({Workspace()}, SmallOptions());
  EXPECT_TRUE(SameGroup(group, again.Sample(5)));
  // One epoch visits every reference once.
  std::vector<std::string> refs;
  for (int i = 8; i < 16; ++i) refs.push_back(data.Sample(i).views[0].name);
  std::sort(refs.begin(), refs.end());
  EXPECT_EQ(std::unique(refs.begin(), refs.end()), refs.end());

  const std::vector<network::TrainingGroup> val = data.ValidationGroups(3);
  ASSERT_EQ(val.size(), 3u);
  EXPECT_EQ(val[0].views[0].image.width(), 64);
  EXPECT_EQ(val[0].views[0].gt_depth.width(), 64);
  EXPECT_GT(val[0].views[0].gt_depth.CountValid(), 1000u);
}

TEST_F(TrainTest, TextModelWithoutPointsUsesDepthRangesAndCameraGeometry) {
  // mary_rose's layout: a text model with no points, and depth_ranges.txt.
  test::TempDir dir;
  const std::string ws = dir / "ws";
  fs::create_directories(ws);
  fs::copy(Workspace() + "/images", ws + "/images");
  colmap::Reconstruction model = colmap::ReadSparseModel(Workspace() + "/sparse");
  const TrainData with_points({Workspace()}, SmallOptions());
  model.points3D.clear();
  for (auto& image : model.images) image.points2D.clear();
  colmap::WriteSparseModel(model, ws + "/sparse", colmap::ModelFormat::kText);
  std::string ranges = "# name dmin dmax\n";
  for (const View& v : with_points.views(0)) {
    ranges += v.name + " " + std::to_string(v.depth_min) + " " + std::to_string(v.depth_max) + "\n";
  }
  WriteTextFileAtomic(ws + "/depth_ranges.txt", ranges);

  const TrainData data({ws}, SmallOptions());
  const WorkspaceSummary& w = data.workspaces()[0];
  EXPECT_EQ(w.num_points, 0);
  EXPECT_EQ(w.depth_range_source, "depth_ranges.txt");
  EXPECT_EQ(w.neighbor_source, "camera geometry");
  EXPECT_FALSE(w.has_ground_truth);
  const ViewSet& views = data.views(0);
  for (size_t i = 0; i < views.size(); ++i) {
    EXPECT_NEAR(views[i].depth_min, with_points.views(0)[i].depth_min, 1e-5);
    // On a ring of 8, the two best neighbours by geometry are the two adjacent views.
    ASSERT_GE(views[i].neighbors.size(), 2u);
    std::vector<int> best(views[i].neighbors.begin(), views[i].neighbors.begin() + 2);
    std::sort(best.begin(), best.end());
    std::vector<int> adjacent{static_cast<int>((i + 1) % 8), static_cast<int>((i + 7) % 8)};
    std::sort(adjacent.begin(), adjacent.end());
    EXPECT_EQ(best, adjacent) << views[i].name;
  }
  EXPECT_NO_THROW(data.Sample(0).Check("sample"));
  EXPECT_TRUE(data.ValidationGroups(4).empty());

  // A view missing from depth_ranges.txt, or an unknown name, is an error naming the file and the image.
  WriteTextFileAtomic(ws + "/depth_ranges.txt", ranges.substr(0, ranges.rfind('\n', ranges.size() - 2) + 1));
  try {
    TrainData bad({ws}, SmallOptions());
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("depth_ranges.txt has no range for image"), std::string::npos) << e.what();
  }
  WriteTextFileAtomic(ws + "/depth_ranges.txt", ranges + "nope.png 1 2\n");
  EXPECT_THROW(TrainData({ws}, SmallOptions()), Error);
}

TEST_F(TrainTest, BadWorkspaceIsAOneLineError) {
  try {
    TrainData data({"/nonexistent/ws"}, SmallOptions());
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/ws is not a folder"), std::string::npos) << e.what();
  }
  test::TempDir dir;
  fs::create_directories(dir / "empty/images");
  EXPECT_THROW(TrainData({dir / "empty"}, SmallOptions()), Error);  // no sparse/
  const test::CommandResult r =
      test::RunCommand(Mvs2() + " train --workspace /nonexistent/ws --out " + dir / "m.pt" + " 2>&1");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("/nonexistent/ws is not a folder"), std::string::npos) << r.output;
  EXPECT_EQ(std::count(r.output.begin(), r.output.end(), '\n'), 1) << r.output;
}

// Issue #17: an image whose header claims more than its file holds is refused, naming the file, before
// OpenCV allocates what the header says (2.7 GB here) or fails with a message that does not name it.
TEST_F(TrainTest, ImagesWhoseHeaderClaimsTooMuchAreOneLineErrorsNamingTheFile) {
  test::TempDir dir;
  const std::string ws = dir / "ws";
  fs::copy(Workspace(), ws, fs::copy_options::recursive);
  std::vector<std::string> names;
  for (const auto& entry : fs::directory_iterator(ws + "/images")) names.push_back(entry.path().string());
  std::sort(names.begin(), names.end());
  ASSERT_FALSE(names.empty());
  const std::string victim = names[0];
  auto be32 = [](uint32_t v) {
    return std::string{static_cast<char>(v >> 24), static_cast<char>(v >> 16), static_cast<char>(v >> 8),
                       static_cast<char>(v)};
  };
  const std::string png = std::string("\x89PNG\r\n\x1a\n", 8) + be32(13) + "IHDR" + be32(30000) + be32(30000) +
                          std::string("\x08\x02\x00\x00\x00", 5) + be32(0) + be32(0) + "IEND" + be32(0xAE426082);
  // An uncompressed TIFF header claiming 60000x60000 grey pixels, with 16 bytes of them.
  std::string tiff("II*\0\x08\0\0\0", 8);
  auto le = [&](uint32_t v, int bytes) {
    for (int k = 0; k < bytes; ++k) tiff += static_cast<char>(v >> (8 * k));
  };
  const uint32_t entries[][3] = {{256, 4, 60000}, {257, 4, 60000}, {258, 3, 8}, {259, 3, 1}, {262, 3, 1},
                                 {273, 4, 8 + 2 + 9 * 12 + 4}, {277, 3, 1}, {278, 4, 60000}, {279, 4, 16}};
  le(9, 2);
  for (const auto& e : entries) {
    le(e[0], 2);
    le(e[1], 2);
    le(1, 4);
    le(e[2], 4);
  }
  le(0, 4);
  tiff += std::string(16, '\0');
  for (const auto& [bytes, expected] :
       std::vector<std::pair<std::string, std::string>>{{png, ": cannot decode PNG: header says 30000x30000"},
                                                        {tiff, ": cannot decode TIFF (image size 60000x60000"}}) {
    WriteTextFileAtomic(victim, bytes);
    try {
      TrainData({ws}, SmallOptions());
      ADD_FAILURE() << "expected an error for " << expected;
    } catch (const Error& e) {
      const std::string what = e.what();
      EXPECT_NE(what.find(victim + expected), std::string::npos) << what;
      EXPECT_EQ(what.find('\n'), std::string::npos) << what;
    }
  }
}

TEST_F(TrainTest, CommandTrainsResumesAndRefusesAMismatchedState) {
  test::TempDir dir;
  const std::string base = Mvs2() + " train --workspace " + Workspace() + " --val_workspace " + Workspace() +
                           " --out " + dir / "models/t.pt" + " --crop 64x48 --num_depths 16 --threads 1" +
                           " --validate_every 2 --val_groups 2 --validation_max_size 64 --log_every 1" +
                           " --report " + dir / "report/t.md" + " --log " + dir / "t.log";
  const test::CommandResult first = test::RunCommand(base + " --iters 2 2>&1");
  ASSERT_EQ(first.exit_code, 0) << first.output;
  EXPECT_NE(first.output.find("[2/2] total"), std::string::npos) << first.output;
  EXPECT_NE(first.output.find("validation: Abs Rel"), std::string::npos) << first.output;
  for (const char* file : {"models/t.pt", "models/t.pt.state", "report/t.md", "report/t_loss.png",
                           "report/t_validation.png", "t.log"}) {
    EXPECT_TRUE(fs::exists(dir / file)) << file;
  }
  const std::string report = ReadFile(dir / "report/t.md");
  EXPECT_NE(report.find("| status | finished |"), std::string::npos) << report;
  EXPECT_NE(report.find("| iterations | 2 of 2 |"), std::string::npos) << report;

  const test::CommandResult resumed = test::RunCommand(base + " --iters 3 2>&1");
  ASSERT_EQ(resumed.exit_code, 0) << resumed.output;
  EXPECT_NE(resumed.output.find("resumed " + dir / "models/t.pt.state" + " at iteration 2"), std::string::npos)
      << resumed.output;
  EXPECT_NE(resumed.output.find("[3/3] total"), std::string::npos) << resumed.output;
  EXPECT_EQ(resumed.output.find("[1/3]"), std::string::npos) << resumed.output;

  const test::CommandResult mismatch =
      test::RunCommand(Mvs2() + " train --workspace " + Workspace() + " --out " + dir / "models/t.pt" +
                       " --crop 64x48 --num_depths 24 --threads 1 --iters 4 --report " + dir / "report/t.md" + " 2>&1");
  EXPECT_NE(mismatch.exit_code, 0);
  EXPECT_NE(mismatch.output.find("was saved with other settings"), std::string::npos) << mismatch.output;
  EXPECT_NE(mismatch.output.find("num_depths"), std::string::npos) << mismatch.output;

  // The exported checkpoint is what DepthInference loads.
  network::DepthInferenceOptions options;
  options.checkpoint_path = dir / "models/t.pt";
  options.num_threads = 1;
  network::DepthInference inference(options);
  EXPECT_EQ(inference.network_options().num_depths, 16);
}

TEST_F(TrainTest, SigtermSavesTheStateBeforeExiting) {
  test::TempDir dir;
  const std::string command = Mvs2() + " train --workspace " + Workspace() + " --out " + dir / "m.pt" +
                              " --crop 64x48 --num_depths 16 --threads 1 --iters 100000 --log_every 1 --report " +
                              dir / "r.md" + " --log " + dir / "log.txt";
  const std::string script = "(" + command + " >/dev/null 2>&1 & pid=$!; for i in $(seq 600); do grep -q '\\[1/' " +
                             dir / "log.txt" + " 2>/dev/null && break; sleep 0.2; done; kill -TERM $pid; wait $pid; " +
                             "echo rc=$?)";
  const test::CommandResult r = test::RunCommand(script);
  EXPECT_NE(r.output.find("rc=143"), std::string::npos) << r.output;
  EXPECT_TRUE(fs::exists(dir / "m.pt.state"));
  EXPECT_TRUE(fs::exists(dir / "m.pt"));
  const std::string log = ReadFile(dir / "log.txt");
  EXPECT_NE(log.find("SIGTERM at iteration"), std::string::npos) << log;
  EXPECT_NE(ReadFile(dir / "r.md").find("interrupted (SIGTERM)"), std::string::npos);
}

TEST(TrainingReportTest, PlotsAndReportAreWritten) {
  test::TempDir dir;
  TrainingReport report;
  report.name = "demo";
  report.status = "running";
  report.iterations = 3;
  report.target_iterations = 10;
  for (int i = 0; i < 3; ++i) {
    network::LossRecord record;
    record.iteration = i;
    record.losses = {{"total", 3.0 - i}, {"unary", 2.0 - 0.5 * i}, {"smoothness", 0.01}};
    report.losses.push_back(record);
  }
  network::ValidationResult v;
  v.iteration = 3;
  v.abs_rel = 0.25;
  v.delta_125 = 0.5;
  report.validation.push_back(v);
  WriteTrainingReport(dir / "docs/demo.md", report);
  const std::string md = ReadFile(dir / "docs/demo.md");
  EXPECT_NE(md.find("![loss curves](demo_loss.png)"), std::string::npos) << md;
  EXPECT_NE(md.find("| 3 | 0.2500 | 0.5000 |"), std::string::npos) << md;
  EXPECT_NE(md.find("| unary | 1.5 |"), std::string::npos) << md;  // mean of the last iterations
  EXPECT_GT(fs::file_size(dir / "docs/demo_loss.png"), 5000u);
  EXPECT_GT(fs::file_size(dir / "docs/demo_validation.png"), 5000u);
  EXPECT_EQ(Smoothed({1, 2, 3, 4, 5}, 3), (std::vector<double>{1.5, 2, 3, 4, 4.5}));
}

TEST(TrainingReportTest, PathsAreWrittenRelativeToTheWorkingDirectory) {
  test::TempDir dir;
  const std::string cwd = fs::current_path().string();
  TrainingReport report;
  report.name = "paths";
  report.checkpoint_path = cwd + "/models/x.pt";
  report.state_path = "models/x.pt.state";
  report.command_line = {"mvs2", "train", "--workspace", cwd + "/train_data/a", "--log=" + cwd + "/../logs/t.log",
                         "--iters", "3"};
  WorkspaceSummary workspace;
  workspace.path = cwd + "/train_data/a";
  report.training_data.push_back(workspace);
  WriteTrainingReport(dir / "r.md", report);
  const std::string md = ReadFile(dir / "r.md");
  EXPECT_EQ(md.find(cwd + "/"), std::string::npos) << md;
  EXPECT_NE(md.find("| checkpoint | `models/x.pt` |"), std::string::npos) << md;
  EXPECT_NE(md.find("| resumable state | `models/x.pt.state` |"), std::string::npos) << md;
  EXPECT_NE(md.find("mvs2 train --workspace train_data/a --log=../logs/t.log --iters 3\n"), std::string::npos) << md;
  EXPECT_NE(md.find("| `train_data/a` |"), std::string::npos) << md;
}

}  // namespace
}  // namespace train
}  // namespace mvs2
