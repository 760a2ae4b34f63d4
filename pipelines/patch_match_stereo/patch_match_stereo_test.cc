#include "pipelines/patch_match_stereo/patch_match_stereo.h"

#include <filesystem>

#include <gtest/gtest.h>
#include <torch/torch.h>

#include "colmap_plugin/dense_io.h"
#include "core/error.h"
#include "core/file_io.h"
#include "network/checkpoint.h"
#include "network/model.h"
#include "pipelines/synth/render.h"
#include "pipelines/synth/workspace.h"
#include "pipelines/synth/writer.h"
#include "tests/test_util.h"

namespace fs = std::filesystem;

namespace mvs2 {
namespace {

// One small rendered scene and one small untrained checkpoint, shared by the tests of this file. The network's
// weights do not matter here: the tests check the workspace contract (which maps, where, what size, resume,
// COLMAP's acceptance), not the depth quality.
class PatchMatchStereoTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new test::TempDir();
    synth::SynthOptions options;
    options.path = "forward";  // small baselines: every view has neighbours under the default view selection
    options.num_views = 6;
    options.width = 160;
    options.height = 120;
    options.supersample = 1;
    options.num_gt_points = 2000;
    options.num_threads = 2;
    options.verbose = false;
    const synth::SynthResult scene = synth::RenderScene(options);
    synth::WriteSynthScene(scene, SynthDir());
    SaveSmallCheckpoint(Checkpoint(), /*num_depths=*/8, /*seed=*/5);
  }
  // An untrained network of the default architecture's shape at a small size.
  static void SaveSmallCheckpoint(const std::string& path, int num_depths, int seed) {
    torch::manual_seed(seed);
    network::NetworkOptions net;
    net.num_depths = num_depths;
    net.base_channels = 2;
    net.feature_channels = 4;
    net.guidance_channels = 4;
    net.regularizer_channels = 2;
    net.spn_iterations = 2;
    network::MVS2Net model(net);
    model->eval();
    network::SaveCheckpoint(path, model);
  }
  static void TearDownTestSuite() { delete dir_; }
  static std::string SynthDir() { return dir_->path() + "/scene"; }
  static std::string Checkpoint() { return dir_->path() + "/net.ckpt"; }

  // A dense workspace as colmap image_undistorter leaves it: images, sparse, no stereo maps.
  static std::string MakeWorkspace(const std::string& name) {
    const std::string ws = dir_->path() + "/" + name;
    MakeWorkspaceFromSynth(SynthDir(), ws);
    fs::remove_all(ws + "/stereo");
    fs::create_directories(ws + "/stereo");
    return ws;
  }

  static PatchMatchStereoOptions Options(const std::string& ws) {
    PatchMatchStereoOptions options;
    options.workspace_path = ws;
    options.weights = Checkpoint();
    options.num_views = 2;
    options.num_threads = 1;
    options.verbose = false;
    return options;
  }

  static std::vector<std::string> MapsOf(const std::string& ws, const std::string& name) {
    return {colmap::MapPath(ws, name, colmap::MapKind::kDepth, "photometric"),
            colmap::MapPath(ws, name, colmap::MapKind::kDepth, "geometric"),
            ws + "/stereo/confidence_maps/" + name + ".bin",
            ws + "/stereo/occlusion_maps/" + name + ".bin"};
  }

  static test::TempDir* dir_;
};

test::TempDir* PatchMatchStereoTest::dir_ = nullptr;

TEST_F(PatchMatchStereoTest, WritesEveryMapAndColmapFusesThem) {
  const std::string ws = MakeWorkspace("full");
  const PatchMatchStereoSummary summary = RunPatchMatchStereo(Options(ws));
  EXPECT_EQ(summary.num_images, 6);
  EXPECT_EQ(summary.num_resumed, 0);
  EXPECT_TRUE(summary.skipped.empty());
  EXPECT_GT(summary.peak_memory_gb, 0.0);
  const std::vector<std::string> names = colmap::ReadFusionConfig(ws + "/stereo/fusion.cfg");
  ASSERT_EQ(names.size(), 6u);
  EXPECT_TRUE(fs::exists(ws + "/stereo/patch-match.cfg"));
  for (const std::string& name : names) {
    for (const std::string& path : MapsOf(ws, name)) {
      const DepthMap map = colmap::ReadDepthMap(path);
      EXPECT_EQ(map.width(), 160) << path;
      EXPECT_EQ(map.height(), 120) << path;
    }
    for (const char* type : {"photometric", "geometric"}) {
      const NormalMap normals = colmap::ReadNormalMap(colmap::MapPath(ws, name, colmap::MapKind::kNormal, type));
      EXPECT_EQ(normals.width(), 160);
      EXPECT_EQ(normals.height(), 120);
    }
    const DepthMap raw = colmap::ReadDepthMap(MapsOf(ws, name)[0]);
    const DepthMap geometric = colmap::ReadDepthMap(MapsOf(ws, name)[1]);
    const DepthMap occlusion = colmap::ReadDepthMap(MapsOf(ws, name)[3]);
    for (size_t p = 0; p < raw.data().size(); ++p) {
      ASSERT_GT(raw.data()[p], 0.0f);
      // Geometric = raw where the check passed, occlusion marks the rest.
      ASSERT_TRUE(geometric.data()[p] == 0.0f || geometric.data()[p] == raw.data()[p]);
      ASSERT_EQ(occlusion.data()[p], geometric.data()[p] > 0 ? 0.0f : 1.0f);
    }
  }
  // The real colmap stereo_fusion accepts the maps. The untrained network's depths agree poorly across views,
  // so the thresholds are loose: this checks the files, not the depth.
  const auto colmap_run = test::RunCommand(
      "QT_QPA_PLATFORM=offscreen colmap stereo_fusion --workspace_path " + ws + " --input_type photometric " +
      "--output_path " + ws + "/fused.ply --StereoFusion.min_num_pixels 2 --StereoFusion.max_reproj_error 50 " +
      "--StereoFusion.max_depth_error 0.5 --StereoFusion.max_normal_error 180");
  ASSERT_EQ(colmap_run.exit_code, 0) << colmap_run.output;
  EXPECT_GT(colmap::ReadFusedPly(ws + "/fused.ply").size(), 100u) << colmap_run.output;
  const auto colmap_geometric = test::RunCommand("QT_QPA_PLATFORM=offscreen colmap stereo_fusion --workspace_path " +
                                                 ws + " --input_type geometric --output_path " + ws + "/geo.ply");
  ASSERT_EQ(colmap_geometric.exit_code, 0) << colmap_geometric.output;
}

TEST_F(PatchMatchStereoTest, RerunResumesAndOverwriteRecomputes) {
  const std::string ws = MakeWorkspace("resume");
  RunPatchMatchStereo(Options(ws));
  const std::vector<std::string> names = colmap::ReadFusionConfig(ws + "/stereo/fusion.cfg");
  ASSERT_EQ(names.size(), 6u);
  const std::string kept = MapsOf(ws, names[0])[0];
  const auto kept_time = fs::last_write_time(kept);
  // One image lost its confidence map (an interrupted run): only it is recomputed, to the same depth.
  const std::string redo = MapsOf(ws, names[3])[0];
  const DepthMap before = colmap::ReadDepthMap(redo);
  fs::remove(MapsOf(ws, names[3])[2]);
  const PatchMatchStereoSummary again = RunPatchMatchStereo(Options(ws));
  EXPECT_EQ(again.num_images, 6);
  EXPECT_EQ(again.num_resumed, 5);
  EXPECT_EQ(fs::last_write_time(kept), kept_time);
  EXPECT_TRUE(fs::exists(MapsOf(ws, names[3])[2]));
  EXPECT_EQ(colmap::ReadDepthMap(redo).data(), before.data());
  const PatchMatchStereoSummary done = RunPatchMatchStereo(Options(ws));
  EXPECT_EQ(done.num_resumed, 6);
  PatchMatchStereoOptions overwrite = Options(ws);
  overwrite.overwrite = true;
  EXPECT_EQ(RunPatchMatchStereo(overwrite).num_resumed, 0);
  EXPECT_NE(fs::last_write_time(kept), kept_time);
}

TEST_F(PatchMatchStereoTest, MaxImageSizeAndPhotometricOnly) {
  const std::string ws = MakeWorkspace("small");
  PatchMatchStereoOptions options = Options(ws);
  options.max_image_size = 80;
  options.geom_consistency = false;
  options.num_depths = 6;
  RunPatchMatchStereo(options);
  for (const std::string& name : colmap::ReadFusionConfig(ws + "/stereo/fusion.cfg")) {
    const DepthMap depth = colmap::ReadDepthMap(colmap::MapPath(ws, name, colmap::MapKind::kDepth, "photometric"));
    EXPECT_EQ(depth.width(), 80);
    EXPECT_EQ(depth.height(), 60);
    EXPECT_EQ(colmap::ReadDepthMap(ws + "/stereo/confidence_maps/" + name + ".bin").width(), 80);
    EXPECT_FALSE(fs::exists(colmap::MapPath(ws, name, colmap::MapKind::kDepth, "geometric")));
  }
  const auto colmap_run = test::RunCommand(
      "QT_QPA_PLATFORM=offscreen colmap stereo_fusion --workspace_path " + ws + " --input_type photometric " +
      "--output_path " + ws + "/fused.ply --StereoFusion.min_num_pixels 2 --StereoFusion.max_reproj_error 50 " +
      "--StereoFusion.max_depth_error 0.5 --StereoFusion.max_normal_error 180");
  ASSERT_EQ(colmap_run.exit_code, 0) << colmap_run.output;
  EXPECT_FALSE(colmap::ReadFusedPly(ws + "/fused.ply").empty()) << colmap_run.output;
}

// --adapt_iters K fine-tunes a copy of the weights on the scene (stereo/mvs2_adapted.pt) before predicting; the
// user's checkpoint is untouched, and a resumed run reuses the adapted copy instead of adapting again.
TEST_F(PatchMatchStereoTest, AdaptItersFineTunesACopyAndARerunReusesIt) {
  const std::string ws = MakeWorkspace("adapt");
  // Training needs the U-Net's coarsest level to hold 2 planes: D = 16 (the shared checkpoint has 8).
  const std::string weights = dir_->path() + "/adapt16.ckpt";
  SaveSmallCheckpoint(weights, /*num_depths=*/16, /*seed=*/6);
  const std::string original = ReadFile(weights);

  PatchMatchStereoOptions options = Options(ws);
  options.weights = weights;
  options.adapt_iters = 2;
  const PatchMatchStereoSummary first = RunPatchMatchStereo(options);
  EXPECT_GT(first.adapt_seconds, 0.0);
  const std::string adapted = ws + "/stereo/mvs2_adapted.pt";
  ASSERT_TRUE(fs::is_regular_file(adapted));
  EXPECT_EQ(ReadFile(weights), original);
  EXPECT_NE(ReadFile(adapted), original);
  EXPECT_TRUE(fs::is_regular_file(ws + "/stereo/mvs2_adapted.txt"));

  // The adapted weights give other depths than the user's checkpoint on the same workspace.
  const std::vector<std::string> names = colmap::ReadFusionConfig(ws + "/stereo/fusion.cfg");
  ASSERT_EQ(names.size(), 6u);
  const std::string redo = MapsOf(ws, names[2])[0];
  const DepthMap adapted_depth = colmap::ReadDepthMap(redo);
  const std::string plain_ws = MakeWorkspace("adapt_plain");
  PatchMatchStereoOptions plain = Options(plain_ws);
  plain.weights = weights;
  RunPatchMatchStereo(plain);
  EXPECT_NE(colmap::ReadDepthMap(MapsOf(plain_ws, names[2])[0]).data(), adapted_depth.data());

  // An interrupted run lost one map: the rerun reuses the adapted copy (no new adaptation), same depth.
  const auto adapted_time = fs::last_write_time(adapted);
  fs::remove(MapsOf(ws, names[2])[2]);
  const PatchMatchStereoSummary again = RunPatchMatchStereo(options);
  EXPECT_EQ(again.num_resumed, 5);
  EXPECT_EQ(again.adapt_seconds, 0.0);
  EXPECT_EQ(fs::last_write_time(adapted), adapted_time);
  EXPECT_EQ(colmap::ReadDepthMap(redo).data(), adapted_depth.data());
}

void ExpectError(const PatchMatchStereoOptions& options, const std::string& part) {
  try {
    RunPatchMatchStereo(options);
    ADD_FAILURE() << "no error, expected one containing '" << part << "'";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(part), std::string::npos) << e.what();
  }
}

TEST_F(PatchMatchStereoTest, BadInputGivesOneClearLine) {
  const std::string ws = MakeWorkspace("errors");
  PatchMatchStereoOptions options = Options(ws + "/nope");
  ExpectError(options, "nope: the workspace folder does not exist");
  options = Options(ws);
  options.workspace_format = "PMVS";
  ExpectError(options, "only --workspace_format COLMAP is supported, got 'PMVS'");
  options = Options(ws);
  options.adapt_iters = -1;
  ExpectError(options, "--adapt_iters must not be negative, got -1");
  options = Options(ws);
  options.weights = ws + "/missing.ckpt";
  ExpectError(options, "missing.ckpt: the network weights file does not exist");
  if (!torch::cuda::is_available()) {
    options = Options(ws);
    options.device = "cuda";
    ExpectError(options, "CUDA is not available");
  }
  // The command line: one line, non-zero exit.
  const std::string mvs2 = test::BuildPath("pipelines/mvs2");
  const auto missing = test::RunCommand(mvs2 + " patch_match_stereo --workspace_path " + ws + "/nope");
  EXPECT_NE(missing.exit_code, 0);
  EXPECT_NE(missing.output.find("nope: the workspace folder does not exist"), std::string::npos) << missing.output;
  const auto bad_format = test::RunCommand(mvs2 + " patch_match_stereo --workspace_path " + ws +
                                           " --workspace_format PMVS --weights " + Checkpoint());
  EXPECT_NE(bad_format.exit_code, 0);
  EXPECT_NE(bad_format.output.find("workspace_format"), std::string::npos) << bad_format.output;
  // No weights anywhere: the message names the paths tried and how to get weights.
  const auto no_weights = test::RunCommand("MVS2_WEIGHTS=" + ws + "/none.pt " + mvs2 +
                                           " patch_match_stereo --workspace_path " + ws);
  EXPECT_NE(no_weights.exit_code, 0);
  EXPECT_NE(no_weights.output.find(ws + "/none.pt"), std::string::npos) << no_weights.output;
  EXPECT_NE(no_weights.output.find("mvs2 train"), std::string::npos) << no_weights.output;
  // And a working run through the command line, with progress per view.
  const auto ok = test::RunCommand(mvs2 + " patch_match_stereo --workspace_path " + ws + " --weights " +
                                   Checkpoint() + " --num_views 2 --num_threads 1 --PatchMatchStereo.max_image_size 64");
  ASSERT_EQ(ok.exit_code, 0) << ok.output;
  EXPECT_NE(ok.output.find("[6/6] depth"), std::string::npos) << ok.output;
  EXPECT_NE(ok.output.find("patch_match_stereo: 6 images (0 resumed, 0 skipped)"), std::string::npos) << ok.output;
}

}  // namespace
}  // namespace mvs2
