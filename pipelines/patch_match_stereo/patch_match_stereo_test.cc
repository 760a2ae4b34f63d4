#include "pipelines/patch_match_stereo/patch_match_stereo.h"

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <set>
#include <sstream>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <torch/torch.h>

#include "colmap_plugin/consistency_graph.h"
#include "colmap_plugin/dense_io.h"
#include "colmap_plugin/sparse_model.h"
#include "colmap_plugin/view_selection.h"
#include "colmap_plugin/sparse_model.h"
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

  // A workspace whose photometric maps are the exact depths (with confidence 1): a run keeps them, and only the
  // geometric pass works, on depths that agree wherever two views see the same surface.
  static std::string MakeWorkspaceWithExactDepth(const std::string& name) {
    const std::string ws = dir_->path() + "/" + name;
    MakeWorkspaceFromSynth(SynthDir(), ws, MapPerturbation(), "photometric");
    fs::create_directories(ws + "/stereo/confidence_maps");
    for (const colmap::Image& image : colmap::ReadSparseModel(ws + "/sparse").images) {
      const DepthMap depth =
          colmap::ReadDepthMap(colmap::MapPath(ws, image.name, colmap::MapKind::kDepth, "photometric"));
      colmap::WriteDepthMap(ws + "/stereo/confidence_maps/" + image.name + ".bin",
                            DepthMap(depth.width(), depth.height(), 1.0f));
    }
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

// A rerun keeps only the maps made from the same inputs and options (stereo/mvs2_records): other planes, a
// changed photo or maps without a record (another program's, an older version's) are recomputed.
TEST_F(PatchMatchStereoTest, RerunWithOtherOptionsOrInputsRecomputesWhatChanged) {
  const std::string ws = MakeWorkspace("stale");
  const PatchMatchStereoSummary first = RunPatchMatchStereo(Options(ws));
  ASSERT_EQ(first.num_images, 6);
  EXPECT_EQ(first.num_stale, 0);
  const std::vector<std::string> names = colmap::ReadFusionConfig(ws + "/stereo/fusion.cfg");
  const DepthMap original = colmap::ReadDepthMap(MapsOf(ws, names[0])[0]);

  PatchMatchStereoOptions planes = Options(ws);
  planes.num_depths = 12;  // the checkpoint's are 8
  const PatchMatchStereoSummary other = RunPatchMatchStereo(planes);
  EXPECT_EQ(other.num_resumed, 0);
  EXPECT_EQ(other.num_stale, 6);
  EXPECT_NE(colmap::ReadDepthMap(MapsOf(ws, names[0])[0]).data(), original.data());
  const PatchMatchStereoSummary back = RunPatchMatchStereo(Options(ws));
  EXPECT_EQ(back.num_stale, 6);
  EXPECT_EQ(colmap::ReadDepthMap(MapsOf(ws, names[0])[0]).data(), original.data());
  // The refinement's propagation is part of the maps' inputs too.
  PatchMatchStereoOptions propagation = Options(ws);
  ASSERT_GT(propagation.refine_views, 0);
  propagation.refine_propagation = 2;
  EXPECT_EQ(RunPatchMatchStereo(propagation).num_stale, 6);
  EXPECT_EQ(RunPatchMatchStereo(propagation).num_resumed, 6);
  EXPECT_EQ(RunPatchMatchStereo(Options(ws)).num_stale, 6);
  // And the fallback's further sources.
  PatchMatchStereoOptions fallback = Options(ws);
  fallback.refine_fallback_views = 2;
  EXPECT_EQ(RunPatchMatchStereo(fallback).num_stale, 6);
  EXPECT_EQ(RunPatchMatchStereo(fallback).num_resumed, 6);
  // And the polish, where there is a propagation to polish.
  PatchMatchStereoOptions polish = propagation;
  polish.refine_polish = true;
  EXPECT_EQ(RunPatchMatchStereo(polish).num_stale, 6);
  EXPECT_EQ(RunPatchMatchStereo(polish).num_resumed, 6);
  // And the bilateral score, the random refinement (where there is a propagation), and the neighbours the
  // geometric filter checks against (only the geometric maps are recomputed then: the photometric ones stay).
  PatchMatchStereoOptions bilateral = propagation;
  bilateral.refine_bilateral = 80.0;
  EXPECT_EQ(RunPatchMatchStereo(bilateral).num_stale, 6);
  EXPECT_EQ(RunPatchMatchStereo(bilateral).num_resumed, 6);
  PatchMatchStereoOptions perturb = bilateral;
  perturb.refine_perturb = 0.95;
  EXPECT_EQ(RunPatchMatchStereo(perturb).num_stale, 6);
  EXPECT_EQ(RunPatchMatchStereo(perturb).num_resumed, 6);
  PatchMatchStereoOptions wider = perturb;
  wider.filter_views = -1;
  const std::string photometric = MapsOf(ws, names[0])[0];
  const auto photometric_time = fs::last_write_time(photometric);
  EXPECT_EQ(RunPatchMatchStereo(wider).num_stale, 6);
  EXPECT_EQ(RunPatchMatchStereo(wider).num_resumed, 6);
  EXPECT_EQ(fs::last_write_time(photometric), photometric_time);
  EXPECT_EQ(RunPatchMatchStereo(Options(ws)).num_stale, 6);

  // One photo changed: its maps, and the geometric maps of the references that use it as a source.
  const colmap::Reconstruction model = colmap::ReadSparseModel(ws + "/sparse");
  const colmap::WorkspaceViewSelection selection = colmap::SelectWorkspaceViews(ws, colmap::ViewSelectionOptions());
  const int changed = model.FindImageByName(names[2]);
  ASSERT_GE(changed, 0);
  int users = 0;
  for (size_t v = 0; v < selection.neighbors.size(); ++v) {
    if (static_cast<int>(v) == changed) continue;
    for (const int n : selection.neighbors[v]) users += n == changed;
  }
  RgbImage photo = colmap::ReadImage(ws + "/images/" + names[2]);
  for (int c = 0; c < photo.width(); ++c) photo.at(0, c, 0) = static_cast<uint8_t>(255 - photo.at(0, c, 0));
  colmap::WriteImage(ws + "/images/" + names[2], photo);
  const PatchMatchStereoSummary after_photo = RunPatchMatchStereo(Options(ws));
  EXPECT_EQ(after_photo.num_stale, 1 + users);
  EXPECT_EQ(after_photo.num_resumed, 6 - 1 - users);

  // Maps without records: recomputed.
  fs::remove_all(ws + "/stereo/mvs2_records");
  const PatchMatchStereoSummary unrecorded = RunPatchMatchStereo(Options(ws));
  EXPECT_EQ(unrecorded.num_resumed, 0);
  EXPECT_EQ(unrecorded.num_stale, 6);
  EXPECT_EQ(RunPatchMatchStereo(Options(ws)).num_resumed, 6);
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

// --PatchMatchStereo.depth_min/depth_max: every view sweeps that range instead of its sparse points' one, so
// the soft-argmin depths lie in it.
TEST_F(PatchMatchStereoTest, DepthMinMaxReplaceEveryViewsRange) {
  const std::string ws = MakeWorkspace("depth_range");
  PatchMatchStereoOptions options = Options(ws);
  options.max_image_size = 64;
  options.geom_consistency = false;
  options.colmap.depth_min = 100.0;
  options.colmap.depth_max = 200.0;
  RunPatchMatchStereo(options);
  const std::vector<std::string> names = colmap::ReadFusionConfig(ws + "/stereo/fusion.cfg");
  ASSERT_EQ(names.size(), 6u);
  const std::string plain_ws = MakeWorkspace("depth_range_plain");
  options = Options(plain_ws);
  options.max_image_size = 64;
  options.geom_consistency = false;
  RunPatchMatchStereo(options);
  for (const std::string& name : names) {
    const DepthMap given = colmap::ReadDepthMap(colmap::MapPath(ws, name, colmap::MapKind::kDepth, "photometric"));
    const DepthMap plain =
        colmap::ReadDepthMap(colmap::MapPath(plain_ws, name, colmap::MapKind::kDepth, "photometric"));
    const auto [lo, hi] = std::minmax_element(given.data().begin(), given.data().end());
    EXPECT_GE(*lo, 100.0f * 0.99f) << name;
    EXPECT_LE(*hi, 200.0f * 1.01f) << name;
    EXPECT_LT(*std::max_element(plain.data().begin(), plain.data().end()), 50.0f) << name;
  }
}

// --PatchMatchStereo.filter false: the geometric maps are the photometric ones, nothing is occluded. A stricter
// filter_min_num_consistent keeps fewer pixels (more than the sources are capped to all of them, as in
// COLMAP), and so does a smaller filter_geom_consistency_max_cost. On exact depths, so that the counts mean
// something.
TEST_F(PatchMatchStereoTest, FilterOptionsShapeTheGeometricMaps) {
  const auto run = [&](const std::string& name, const ColmapPatchMatchOptions& colmap) {
    const std::string ws = MakeWorkspaceWithExactDepth(name);
    PatchMatchStereoOptions options = Options(ws);
    options.colmap = colmap;
    const PatchMatchStereoSummary summary = RunPatchMatchStereo(options);
    EXPECT_EQ(summary.num_images, 6);
    return ws;
  };
  ColmapPatchMatchOptions unfiltered;
  unfiltered.filter = false;
  const std::string ws = run("filter_off", unfiltered);
  const std::vector<std::string> names = colmap::ReadFusionConfig(ws + "/stereo/fusion.cfg");
  ASSERT_EQ(names.size(), 6u);
  for (const std::string& name : names) {
    const DepthMap raw = colmap::ReadDepthMap(colmap::MapPath(ws, name, colmap::MapKind::kDepth, "photometric"));
    ASSERT_GT(raw.CountValid(), raw.NumPixels() / 2);
    EXPECT_EQ(colmap::ReadDepthMap(colmap::MapPath(ws, name, colmap::MapKind::kDepth, "geometric")).data(), raw.data());
    const DepthMap occlusion = colmap::ReadDepthMap(ws + "/stereo/occlusion_maps/" + name + ".bin");
    EXPECT_EQ(occlusion.CountValid(), 0u) << name;
  }

  ColmapPatchMatchOptions two, capped, strict_cost;
  two.filter_min_num_consistent = 2;
  capped.filter_min_num_consistent = 5;
  strict_cost.filter_geom_consistency_max_cost = 0.1;
  const std::string ws_plain = run("filter_plain", ColmapPatchMatchOptions());
  const std::string ws_two = run("filter_two", two), ws_capped = run("filter_capped", capped);
  const std::string ws_strict = run("filter_strict", strict_cost);
  size_t kept_plain = 0, kept_two = 0, kept_strict = 0;
  for (const std::string& name : names) {
    const auto geometric = [&](const std::string& w) {
      return colmap::ReadDepthMap(colmap::MapPath(w, name, colmap::MapKind::kDepth, "geometric"));
    };
    const DepthMap g_plain = geometric(ws_plain), g_two = geometric(ws_two), g_strict = geometric(ws_strict);
    for (size_t p = 0; p < g_plain.data().size(); ++p) {
      if (g_two.data()[p] > 0) {
        ASSERT_GT(g_plain.data()[p], 0.0f) << name << " pixel " << p;
      }
      if (g_strict.data()[p] > 0) {
        ASSERT_GT(g_plain.data()[p], 0.0f) << name << " pixel " << p;
      }
    }
    EXPECT_EQ(geometric(ws_capped).data(), g_two.data()) << name;
    kept_plain += g_plain.CountValid();
    kept_two += g_two.CountValid();
    kept_strict += g_strict.CountValid();
  }
  std::cout << "geometric pixels kept: " << kept_plain << " (defaults), " << kept_two
            << " (filter_min_num_consistent 2), " << kept_strict << " (filter_geom_consistency_max_cost 0.1)"
            << std::endl;
  EXPECT_GT(kept_two, kept_plain / 4);
  EXPECT_LT(kept_two, kept_plain);
  EXPECT_LT(kept_strict, kept_plain);
}

TEST_F(PatchMatchStereoTest, GpuIndexMeansCudaK) {
  if (torch::cuda::is_available()) GTEST_SKIP() << "this LibTorch has CUDA: the error cannot be seen here";
  const std::string ws = MakeWorkspace("gpu");
  PatchMatchStereoOptions options = Options(ws);
  options.colmap.gpu_index = "0";
  ExpectError(options, "device 'cuda:0' requested, but CUDA is not available");
  options.colmap.gpu_index = "1,0";
  ExpectError(options, "device 'cuda:1' requested, but CUDA is not available");
}

// A workspace image whose file is gone: an error naming it, or with allow_missing_files a skipped image that
// is no reference and no source.
TEST_F(PatchMatchStereoTest, AllowMissingFilesSkipsImagesWithoutAFile) {
  const std::string ws = MakeWorkspace("missing");
  const colmap::Reconstruction model = colmap::ReadSparseModel(ws + "/sparse");
  const std::string gone = model.images[2].name;
  fs::remove(ws + "/images/" + gone);
  PatchMatchStereoOptions options = Options(ws);
  options.max_image_size = 64;
  ExpectError(options, ws + "/images/" + gone + ": image file missing");
  EXPECT_FALSE(fs::exists(ws + "/stereo/fusion.cfg"));
  options.colmap.allow_missing_files = true;
  const PatchMatchStereoSummary summary = RunPatchMatchStereo(options);
  EXPECT_EQ(summary.num_images, 5);
  ASSERT_EQ(summary.skipped.size(), 1u);
  EXPECT_THAT(summary.skipped[0], ::testing::StartsWith(gone + ": image file "));
  const std::vector<std::string> names = colmap::ReadFusionConfig(ws + "/stereo/fusion.cfg");
  EXPECT_EQ(names.size(), 5u);
  EXPECT_EQ(std::count(names.begin(), names.end(), gone), 0);
  EXPECT_FALSE(fs::exists(colmap::MapPath(ws, gone, colmap::MapKind::kDepth, "photometric")));
}

// --config_path: that file's references and sources instead of WORKSPACE/stereo/patch-match.cfg, which is
// neither read nor written.
TEST_F(PatchMatchStereoTest, ConfigPathIsReadInsteadOfTheWorkspacesFile) {
  const std::string ws = MakeWorkspace("config");
  const colmap::Reconstruction model = colmap::ReadSparseModel(ws + "/sparse");
  std::vector<colmap::PatchMatchEntry> entries(2);
  entries[0].ref_image = model.images[1].name;
  entries[0].src_images = {model.images[0].name, model.images[2].name};
  entries[1].ref_image = model.images[4].name;
  entries[1].kind = colmap::PatchMatchEntry::Kind::kAuto;
  entries[1].auto_count = 2;
  const std::string config = dir_->path() + "/my-patch-match.cfg";
  colmap::WritePatchMatchConfig(config, entries);
  const std::string before = ReadFile(config);
  PatchMatchStereoOptions options = Options(ws);
  options.max_image_size = 64;
  options.colmap.config_path = config;
  const PatchMatchStereoSummary summary = RunPatchMatchStereo(options);
  EXPECT_EQ(summary.num_images, 2);
  EXPECT_EQ(colmap::ReadFusionConfig(ws + "/stereo/fusion.cfg"),
            (std::vector<std::string>{model.images[1].name, model.images[4].name}));
  EXPECT_FALSE(fs::exists(ws + "/stereo/patch-match.cfg"));
  EXPECT_EQ(ReadFile(config), before);
  options.colmap.config_path = dir_->path() + "/none.cfg";
  ExpectError(options, "none.cfg: the --config_path file does not exist");
}

// --PatchMatchStereo.write_consistency_graph: COLMAP's graph of every reference, whose images are the model's
// indices (file order) of the sources each pixel agreed with: a pixel kept by the filter has one, a filtered
// one none. With an image dropped (allow_missing_files) the indices stay the model's.
TEST_F(PatchMatchStereoTest, ConsistencyGraphsNameTheAgreeingSourcesByModelIndex) {
  const std::string ws = MakeWorkspaceWithExactDepth("graph");
  const colmap::Reconstruction model = colmap::ReadSparseModel(ws + "/sparse");
  fs::remove(ws + "/images/" + model.images[0].name);
  PatchMatchStereoOptions options = Options(ws);
  options.colmap.allow_missing_files = true;
  options.colmap.write_consistency_graph = true;
  RunPatchMatchStereo(options);
  const std::vector<colmap::PatchMatchEntry> config = colmap::ReadPatchMatchConfig(ws + "/stereo/patch-match.cfg");
  const std::vector<std::string> names = colmap::ReadFusionConfig(ws + "/stereo/fusion.cfg");
  ASSERT_EQ(names.size(), 5u);
  size_t records = 0;
  std::set<int> seen;
  for (const std::string& name : names) {
    // The sources: the first two listed for it that still have an image file.
    std::set<int> sources;
    for (const colmap::PatchMatchEntry& entry : config) {
      if (entry.ref_image != name) continue;
      for (const std::string& src : entry.src_images) {
        if (src != model.images[0].name && sources.size() < 2) sources.insert(model.FindImageByName(src));
      }
    }
    const colmap::ConsistencyGraph graph = colmap::ReadConsistencyGraph(ws + "/stereo/consistency_graphs/" + name + ".geometric.bin");
    const DepthMap geometric = colmap::ReadDepthMap(colmap::MapPath(ws, name, colmap::MapKind::kDepth, "geometric"));
    ASSERT_EQ(graph.width(), geometric.width());
    ASSERT_EQ(graph.height(), geometric.height());
    // The records, walked once: (row, col) -> images.
    std::map<std::pair<int, int>, std::vector<int>> pixels;
    const std::vector<int32_t>& data = graph.data();
    for (size_t i = 0; i < data.size(); i += 3 + data[i + 2]) {
      pixels[{data[i + 1], data[i]}].assign(data.begin() + i + 3, data.begin() + i + 3 + data[i + 2]);
    }
    ASSERT_EQ(pixels.size(), graph.NumPixels());
    if (!pixels.empty()) {
      EXPECT_EQ(graph.ImagesAt(pixels.begin()->first.first, pixels.begin()->first.second), pixels.begin()->second);
    }
    for (int row = 0; row < graph.height(); ++row) {
      for (int col = 0; col < graph.width(); ++col) {
        const auto it = pixels.find({row, col});
        ASSERT_EQ(it != pixels.end(), geometric.at(row, col) > 0) << name << " row " << row << " col " << col;
        if (it == pixels.end()) continue;
        for (const int image : it->second) {
          ASSERT_EQ(sources.count(image), 1u) << name << ": image " << image;
          seen.insert(image);
        }
      }
    }
    records += graph.NumPixels();
  }
  EXPECT_GT(records, 0u);
  EXPECT_EQ(seen.count(0), 0u);
  EXPECT_GT(seen.size(), 2u);
}

// --mask_path: masked pixels (here the left half, masks at the images' size, maps at 80x60) have no depth and no
// confidence in either pass; a missing mask is an error, or with allow_missing_files an unmasked image.
TEST_F(PatchMatchStereoTest, MaskedPixelsNeverBecomeDepth) {
  const std::string ws = MakeWorkspace("masks");
  const std::string masks = dir_->path() + "/masks";
  const colmap::Reconstruction model = colmap::ReadSparseModel(ws + "/sparse");
  for (const colmap::Image& image : model.images) {
    Mask mask(160, 120, 255);
    for (int r = 0; r < 120; ++r)
      for (int c = 0; c < 80; ++c) mask.at(r, c) = 0;
    fs::create_directories(fs::path(masks + "/" + image.name).parent_path());
    colmap::WriteMask(masks + "/" + image.name + ".png", mask);
  }
  PatchMatchStereoOptions options = Options(ws);
  options.max_image_size = 80;
  options.mask_path = masks;
  options.colmap.filter = false;  // the geometric depth is then all of what the mask leaves
  RunPatchMatchStereo(options);
  for (const std::string& name : colmap::ReadFusionConfig(ws + "/stereo/fusion.cfg")) {
    for (const std::string& path : {colmap::MapPath(ws, name, colmap::MapKind::kDepth, "photometric"),
                                    colmap::MapPath(ws, name, colmap::MapKind::kDepth, "geometric"),
                                    ws + "/stereo/confidence_maps/" + name + ".bin"}) {
      const DepthMap map = colmap::ReadDepthMap(path);
      ASSERT_EQ(map.width(), 80);
      for (int r = 0; r < 60; ++r) {
        for (int c = 0; c < 80; ++c) {
          if (c < 40) {
            ASSERT_EQ(map.at(r, c), 0.0f) << path << " row " << r << " col " << c;
          } else {
            ASSERT_GT(map.at(r, c), 0.0f) << path << " row " << r << " col " << c;
          }
        }
      }
    }
  }
  const std::string first = model.images[0].name;
  fs::remove(masks + "/" + first + ".png");
  options.overwrite = true;
  ExpectError(options, masks + "/" + first + ".png: mask file missing for image '" + first + "'");
  options.colmap.allow_missing_files = true;
  const PatchMatchStereoSummary summary = RunPatchMatchStereo(options);
  EXPECT_THAT(summary.warnings, ::testing::Contains(::testing::HasSubstr(first + ": no mask")));
  const DepthMap unmasked = colmap::ReadDepthMap(colmap::MapPath(ws, first, colmap::MapKind::kDepth, "photometric"));
  EXPECT_EQ(unmasked.CountValid(), unmasked.NumPixels());
}

// COLMAP's scripts, run with `mvs2` in place of `colmap` and nothing else changed.
//
// The dense part of what COLMAP 3.8's image_undistorter writes into run-colmap-geometric.sh, character for
// character (the meshers that follow are COLMAP's own; the test checks that the real undistorter writes this).
constexpr char kUndistorterScript[] = R"(# You must set $COLMAP_EXE_PATH to 
# the directory containing the COLMAP executables.
$COLMAP_EXE_PATH/colmap patch_match_stereo \
  --workspace_path . \
  --workspace_format COLMAP \
  --PatchMatchStereo.max_image_size 2000 \
  --PatchMatchStereo.geom_consistency true
$COLMAP_EXE_PATH/colmap stereo_fusion \
  --workspace_path . \
  --workspace_format COLMAP \
  --input_type geometric \
  --output_path ./fused.ply
)";

// The dense steps of COLMAP's command-line tutorial (doc/cli.rst).
constexpr char kTutorialScript[] = R"(colmap patch_match_stereo \
    --workspace_path $DATASET_PATH/dense \
    --workspace_format COLMAP \
    --PatchMatchStereo.geom_consistency true

colmap stereo_fusion \
    --workspace_path $DATASET_PATH/dense \
    --workspace_format COLMAP \
    --input_type geometric \
    --output_path $DATASET_PATH/dense/fused.ply
)";

// Every PatchMatchStereo option at COLMAP 3.8's default (src/mvs/patch_match.h), as scripts written from the
// GUI's settings pass them; booleans as 1/0.
constexpr char kEveryOptionScript[] = R"(colmap patch_match_stereo \
  --workspace_path $DATASET_PATH/dense \
  --workspace_format COLMAP \
  --PatchMatchStereo.max_image_size -1 \
  --PatchMatchStereo.gpu_index -1 \
  --PatchMatchStereo.depth_min -1 \
  --PatchMatchStereo.depth_max -1 \
  --PatchMatchStereo.window_radius 5 \
  --PatchMatchStereo.window_step 1 \
  --PatchMatchStereo.sigma_spatial -1 \
  --PatchMatchStereo.sigma_color 0.2 \
  --PatchMatchStereo.num_samples 15 \
  --PatchMatchStereo.ncc_sigma 0.6 \
  --PatchMatchStereo.min_triangulation_angle 1 \
  --PatchMatchStereo.incident_angle_sigma 0.9 \
  --PatchMatchStereo.num_iterations 5 \
  --PatchMatchStereo.geom_consistency 1 \
  --PatchMatchStereo.geom_consistency_regularizer 0.3 \
  --PatchMatchStereo.geom_consistency_max_cost 3 \
  --PatchMatchStereo.filter 1 \
  --PatchMatchStereo.filter_min_ncc 0.1 \
  --PatchMatchStereo.filter_min_triangulation_angle 3 \
  --PatchMatchStereo.filter_min_num_consistent 2 \
  --PatchMatchStereo.filter_geom_consistency_max_cost 1 \
  --PatchMatchStereo.cache_size 32 \
  --PatchMatchStereo.allow_missing_files 0 \
  --PatchMatchStereo.write_consistency_graph 0
)";

// COLMAP's patch-match parameters, which the network has no use for: one warning each when given.
const std::vector<std::string> kIgnoredOptions = {
    "window_radius",        "window_step",    "sigma_spatial",
    "sigma_color",          "num_samples",    "ncc_sigma",
    "min_triangulation_angle", "incident_angle_sigma", "num_iterations",
    "geom_consistency_regularizer", "geom_consistency_max_cost", "filter_min_ncc"};

std::string WithMvs2(std::string script) {
  for (size_t at = script.find("colmap "); at != std::string::npos; at = script.find("colmap ", at)) {
    script.replace(at, 7, "mvs2 ");
  }
  return script;
}

std::vector<std::string> WarningLines(const std::string& output) {
  std::vector<std::string> lines;
  std::istringstream in(output);
  for (std::string line; std::getline(in, line);) {
    if (line.find("warning") != std::string::npos) lines.push_back(line);
  }
  return lines;
}

// Runs `script` (mvs2 for colmap) in `cwd` with DATASET_PATH and COLMAP_EXE_PATH set and the test checkpoint as
// the default weights.
test::CommandResult RunScript(const std::string& script, const std::string& cwd, const std::string& dataset,
                              const std::string& weights) {
  const std::string path = cwd + "/script.sh";
  WriteTextFileAtomic(path, WithMvs2(script));
  const std::string bin = fs::path(test::BuildPath("pipelines/mvs2")).parent_path().string();
  return test::RunCommand("cd " + cwd + " && PATH=" + bin + ":$PATH COLMAP_EXE_PATH=" + bin + " DATASET_PATH=" +
                          dataset + " MVS2_WEIGHTS=" + weights + " sh -e script.sh");
}

void ExpectEveryMap(const std::string& ws, int width) {
  const std::vector<std::string> names = colmap::ReadFusionConfig(ws + "/stereo/fusion.cfg");
  EXPECT_EQ(names.size(), 6u);
  for (const std::string& name : names) {
    for (const char* type : {"photometric", "geometric"}) {
      EXPECT_EQ(colmap::ReadDepthMap(colmap::MapPath(ws, name, colmap::MapKind::kDepth, type)).width(), width)
          << name << " " << type;
      EXPECT_TRUE(fs::exists(colmap::MapPath(ws, name, colmap::MapKind::kNormal, type))) << name << " " << type;
    }
  }
}

// Every file under WORKSPACE/stereo (relative path -> bytes), temporaries included: a chunked run must leave
// exactly the files, and the bytes, of one process.
std::map<std::string, std::string> StereoFiles(const std::string& ws) {
  std::map<std::string, std::string> files;
  for (const auto& entry : fs::recursive_directory_iterator(ws + "/stereo")) {
    if (entry.is_regular_file()) files[fs::relative(entry.path(), ws).string()] = ReadFile(entry.path().string());
  }
  return files;
}

TEST_F(PatchMatchStereoTest, ChunksRunningAtOnceEqualOneProcess) {
  const std::string whole = MakeWorkspace("chunks_whole");
  ASSERT_EQ(RunPatchMatchStereo(Options(whole)).num_images, 6);

  // The real command, two chunks at once per pass, as a job array on a shared filesystem runs them: the
  // photometric pass of every chunk, then the geometric one. One chunk by range, the other by list.
  const std::string ws = MakeWorkspace("chunks");
  const std::vector<std::string> names = colmap::ReadFusionConfig(whole + "/stereo/fusion.cfg");
  ASSERT_EQ(names.size(), 6u);
  WriteTextFileAtomic(ws + "/chunk1.txt", "# second chunk\n" + names[4] + "\n\n" + names[3] + "\n" + names[5] + "\n");
  const std::string command = test::BuildPath("pipelines/mvs2") + " patch_match_stereo --workspace_path " + ws +
                              " --weights " + Checkpoint() + " --num_views 2 --num_threads 1";
  const auto both_chunks = [&](const std::string& pass) {
    return test::RunCommand("(" + command + pass + " --image_range 0:3 > " + ws + "/a.log 2>&1; echo $? > " + ws +
                            "/a.rc) & (" + command + pass + " --image_list " + ws + "/chunk1.txt > " + ws +
                            "/b.log 2>&1; echo $? > " + ws + "/b.rc) & wait; cat " + ws + "/a.log " + ws +
                            "/b.log; test \"$(cat " + ws + "/a.rc)$(cat " + ws + "/b.rc)\" = 00");
  };
  // The geometric pass of a chunk before the other chunk's photometric maps exist: one line naming the need.
  const auto early =
      test::RunCommand(command + " --image_range 0:3 --PatchMatchStereo.geom_consistency true 2>&1");
  EXPECT_NE(early.exit_code, 0) << early.output;
  EXPECT_THAT(early.output, ::testing::HasSubstr("needs the photometric maps of"));
  EXPECT_THAT(early.output, ::testing::HasSubstr("--PatchMatchStereo.geom_consistency false first"));

  const auto photometric = both_chunks(" --PatchMatchStereo.geom_consistency false");
  ASSERT_EQ(photometric.exit_code, 0) << photometric.output;
  EXPECT_THAT(photometric.output, ::testing::HasSubstr("patch_match_stereo: 3 images of 6 ("));
  std::map<std::string, fs::file_time_type> photometric_times;
  for (const std::string& name : names) {
    const std::string path = colmap::MapPath(ws, name, colmap::MapKind::kDepth, "photometric");
    photometric_times[path] = fs::last_write_time(path);
  }
  const auto geometric = both_chunks("");
  ASSERT_EQ(geometric.exit_code, 0) << geometric.output;
  // The second pass kept every photometric map (each chunk resumes its own, and never writes another's).
  for (const auto& [path, time] : photometric_times) EXPECT_EQ(fs::last_write_time(path), time) << path;

  const std::map<std::string, std::string> expected = StereoFiles(whole), got = StereoFiles(ws);
  std::vector<std::string> expected_names, got_names;
  for (const auto& [name, bytes] : expected) expected_names.push_back(name);
  for (const auto& [name, bytes] : got) got_names.push_back(name);
  ASSERT_EQ(got_names, expected_names);
  for (const auto& [name, bytes] : expected) EXPECT_TRUE(got.at(name) == bytes) << name << " differs";

  // A bad range and an unknown name: one line each, naming the problem.
  // A range past the last reference (the tail of an array sized by the photos, before SfM) computes nothing.
  const auto past = test::RunCommand(command + " --image_range 6:9 2>&1");
  EXPECT_EQ(past.exit_code, 0) << past.output;
  EXPECT_THAT(past.output, ::testing::HasSubstr("starts past the last of the 6 references of " + ws +
                                                ": nothing to compute"));
  EXPECT_TRUE(StereoFiles(ws) == got) << "a chunk past the end changed the workspace";
  const auto bad = test::RunCommand(command + " --image_range 3:3 2>&1");
  EXPECT_NE(bad.exit_code, 0);
  EXPECT_THAT(bad.output, ::testing::HasSubstr("--image_range must be A:B with 0 <= A < B"));
  WriteTextFileAtomic(ws + "/unknown.txt", names[0] + "\nno_such.png\n");
  const auto unknown = test::RunCommand(command + " --image_list " + ws + "/unknown.txt 2>&1");
  EXPECT_NE(unknown.exit_code, 0);
  EXPECT_THAT(unknown.output, ::testing::HasSubstr(ws + "/unknown.txt:2: image 'no_such.png' is not in the sparse model"));
}

TEST_F(PatchMatchStereoTest, UndistortersScriptRunsWithMvs2) {
  // A workspace exactly as colmap image_undistorter leaves it, its script included.
  const std::string ws = dir_->path() + "/undistorted";
  const auto undistort = test::RunCommand("QT_QPA_PLATFORM=offscreen colmap image_undistorter --image_path " +
                                          SynthDir() + "/images --input_path " + SynthDir() + "/sparse --output_path " +
                                          ws);
  ASSERT_EQ(undistort.exit_code, 0) << undistort.output;
  const std::string written = ReadFile(ws + "/run-colmap-geometric.sh");
  ASSERT_EQ(written.substr(0, std::string(kUndistorterScript).size()), kUndistorterScript) << written;
  const auto run = RunScript(kUndistorterScript, ws, ws, Checkpoint());
  ASSERT_EQ(run.exit_code, 0) << run.output;
  ExpectEveryMap(ws, 160);
  EXPECT_TRUE(fs::exists(ws + "/fused.ply")) << run.output;
  EXPECT_THAT(WarningLines(run.output), ::testing::IsEmpty()) << run.output;
}

TEST_F(PatchMatchStereoTest, TutorialAndEveryOptionAtColmapsDefaultsRunWithMvs2) {
  const std::string dataset = dir_->path() + "/tutorial";
  const std::string ws = MakeWorkspace("tutorial/dense");
  const auto tutorial = RunScript(kTutorialScript, dataset, dataset, Checkpoint());
  ASSERT_EQ(tutorial.exit_code, 0) << tutorial.output;
  ExpectEveryMap(ws, 160);
  EXPECT_TRUE(fs::exists(ws + "/fused.ply"));
  EXPECT_THAT(WarningLines(tutorial.output), ::testing::IsEmpty()) << tutorial.output;

  // Every option: the honoured ones at their defaults change nothing worth a word, each ignored one warns once.
  fs::remove_all(ws + "/stereo");
  const auto every = RunScript(kEveryOptionScript, dataset, dataset, Checkpoint());
  ASSERT_EQ(every.exit_code, 0) << every.output;
  ExpectEveryMap(ws, 160);
  const std::vector<std::string> warnings = WarningLines(every.output);
  EXPECT_EQ(warnings.size(), kIgnoredOptions.size()) << every.output;
  for (const std::string& option : kIgnoredOptions) {
    const std::string line = "patch_match_stereo: warning: --PatchMatchStereo." + option +
                             " does not apply to the network (COLMAP's patch-match parameter), ignored";
    EXPECT_EQ(std::count(warnings.begin(), warnings.end(), line), 1) << line << "\n" << every.output;
  }
}

// --project_path: the .ini COLMAP itself writes (project_generator: every section of every command), with
// write_consistency_graph switched on in it; the command line's max_image_size wins over the file's.
TEST_F(PatchMatchStereoTest, ColmapProjectFileIsReadAndTheCommandLineWins) {
  const std::string ws = MakeWorkspace("project");
  const std::string ini = dir_->path() + "/project.ini";
  const auto generate = test::RunCommand("QT_QPA_PLATFORM=offscreen colmap project_generator --output_path " + ini);
  ASSERT_EQ(generate.exit_code, 0) << generate.output;
  std::string text = ReadFile(ini);
  ASSERT_NE(text.find("[PatchMatchStereo]"), std::string::npos) << text;
  const size_t at = text.find("write_consistency_graph=false");
  ASSERT_NE(at, std::string::npos) << text;
  text.replace(at, 29, "write_consistency_graph=true");
  WriteTextFileAtomic(ini, text);
  const std::string mvs2 = test::BuildPath("pipelines/mvs2");
  const auto run = test::RunCommand(mvs2 + " patch_match_stereo --project_path " + ini + " --workspace_path " + ws +
                                    " --weights " + Checkpoint() + " --PatchMatchStereo.max_image_size 64");
  ASSERT_EQ(run.exit_code, 0) << run.output;
  ExpectEveryMap(ws, 64);
  for (const std::string& name : colmap::ReadFusionConfig(ws + "/stereo/fusion.cfg")) {
    EXPECT_EQ(colmap::ReadConsistencyGraph(ws + "/stereo/consistency_graphs/" + name + ".geometric.bin").width(), 64);
  }
  EXPECT_NE(run.output.find("options of other COLMAP commands ignored"), std::string::npos) << run.output;
  const std::vector<std::string> warnings = WarningLines(run.output);
  EXPECT_EQ(warnings.size(), kIgnoredOptions.size()) << run.output;
  for (const std::string& option : kIgnoredOptions) {
    EXPECT_EQ(std::count_if(warnings.begin(), warnings.end(),
                            [&](const std::string& line) {
                              return line.find("--PatchMatchStereo." + option + " does not apply") != std::string::npos;
                            }),
              1)
        << option << "\n" << run.output;
  }
}

// What is not an option of COLMAP's patch_match_stereo still fails, with boost's one line, on the command line
// and in the project file; PMVS workspaces are refused with one line.
TEST_F(PatchMatchStereoTest, UnknownOptionsAndPmvsFailWithOneLine) {
  const std::string ws = MakeWorkspace("unknown");
  const std::string mvs2 = test::BuildPath("pipelines/mvs2") + " patch_match_stereo --workspace_path " + ws +
                           " --weights " + Checkpoint();
  const auto one_line = [](const test::CommandResult& r, const std::string& part) {
    EXPECT_NE(r.exit_code, 0) << r.output;
    EXPECT_NE(r.output.find(part), std::string::npos) << r.output;
    std::string trimmed = r.output;
    while (!trimmed.empty() && trimmed.back() == '\n') trimmed.pop_back();
    EXPECT_EQ(std::count(trimmed.begin(), trimmed.end(), '\n'), 0) << r.output;
  };
  one_line(test::RunCommand(mvs2 + " --PatchMatchStereo.no_such 1"), "unrecognised option '--PatchMatchStereo.no_such'");
  const std::string ini = dir_->path() + "/unknown.ini";
  WriteTextFileAtomic(ini, "log_level=2\n[PatchMatchStereo]\nwindow_radius=5\nno_such=1\n");
  one_line(test::RunCommand(mvs2 + " --project_path " + ini), "unrecognised option 'PatchMatchStereo.no_such'");
  one_line(test::RunCommand(mvs2 + " --PatchMatchStereo.filter maybe"), "PatchMatchStereo.filter");
  one_line(test::RunCommand(mvs2 + " --workspace_format PMVS --pmvs_option_name option-all"),
           "only --workspace_format COLMAP is supported, got 'PMVS'");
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
