#include "pipelines/stereo_fusion/stereo_fusion.h"

#include <filesystem>

#include <gtest/gtest.h>

#include "colmap_plugin/dense_io.h"
#include "colmap_plugin/sparse_model.h"
#include "core/depth_geometry.h"
#include "core/error.h"
#include "core/file_io.h"
#include "pipelines/eval/cloud.h"
#include "pipelines/synth/render.h"
#include "pipelines/synth/workspace.h"
#include "pipelines/synth/writer.h"
#include "tests/test_util.h"

namespace fs = std::filesystem;

namespace mvs2 {
namespace {

// One small rendered scene shared by the tests of this file (rendering is the slow part).
class StereoFusionTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new test::TempDir();
    synth::SynthOptions options;
    options.num_views = 8;
    options.width = 320;
    options.height = 240;
    options.num_gt_points = 60000;
    options.verbose = false;
    scene_ = new synth::SynthResult(synth::RenderScene(options));
    synth::WriteSynthScene(*scene_, SynthDir());
  }
  static void TearDownTestSuite() {
    delete scene_;
    delete dir_;
  }
  static std::string SynthDir() { return dir_->path() + "/scene"; }

  // Pixel footprint at the median depth of the objects: the natural unit of fusion accuracy.
  static double Footprint() {
    std::vector<float> depths;
    for (const auto& view : scene_->views)
      for (float d : view.depth.data())
        if (d > 0) depths.push_back(d);
    std::nth_element(depths.begin(), depths.begin() + depths.size() / 2, depths.end());
    return depths[depths.size() / 2] / scene_->views[0].view.camera.fx();
  }

  static eval::CloudEvalResult Evaluate(const std::string& ply, double tau) {
    eval::CloudEvalOptions options;
    options.crop = true;
    options.bbox = scene_->scene->roi;
    options.taus = {tau};
    return eval::EvaluateCloudFiles(SynthDir() + "/gt/points.ply", ply, options);
  }

  static test::TempDir* dir_;
  static synth::SynthResult* scene_;
};

test::TempDir* StereoFusionTest::dir_ = nullptr;
synth::SynthResult* StereoFusionTest::scene_ = nullptr;

TEST_F(StereoFusionTest, ExactMapsFuseOntoTheSurfaceAndCoverIt) {
  const std::string ws = dir_->path() + "/exact";
  MakeWorkspaceFromSynth(SynthDir(), ws);
  StereoFusionOptions options;
  options.workspace_path = ws;
  options.fusion.min_num_pixels = 2;  // the truth holds every surface point seen by two views
  const StereoFusionSummary summary = RunStereoFusion(options);
  EXPECT_EQ(summary.num_images, 8u);
  EXPECT_TRUE(summary.skipped.empty());
  ASSERT_TRUE(fs::exists(ws + "/fused.ply"));
  ASSERT_TRUE(fs::exists(ws + "/fused.ply.vis"));
  const double footprint = Footprint();
  const eval::CloudEvalResult result = Evaluate(ws + "/fused.ply", 2 * footprint);
  // The truth is a sampling of the surface with its own spacing; distances below it are sampling, not error.
  EXPECT_LT(result.accuracy_mean, 0.2 * footprint + scene_->gt_point_spacing)
      << "footprint " << footprint << ", gt spacing " << scene_->gt_point_spacing;
  EXPECT_GT(result.scores[0].recall, 0.95);
  EXPECT_GT(result.scores[0].precision, 0.98);
}

TEST_F(StereoFusionTest, OutliersAndAOneViewErrorAreRejected) {
  const std::string clean_ws = dir_->path() + "/clean";
  MakeWorkspaceFromSynth(SynthDir(), clean_ws);
  const std::string ws = dir_->path() + "/outliers";
  MapPerturbation perturbation;
  perturbation.outlier_fraction = 0.1;
  MakeWorkspaceFromSynth(SynthDir(), ws, perturbation);
  // A wrong-depth region visible in one view only: the centre of view 0 pushed 10% further away.
  const std::string name = scene_->views[0].view.name;
  const std::string path = colmap::MapPath(ws, name, colmap::MapKind::kDepth, "geometric");
  DepthMap depth = colmap::ReadDepthMap(path);
  const View& view0 = scene_->views[0].view;
  std::vector<Eigen::Vector3d> wrong;
  for (int r = depth.height() / 3; r < 2 * depth.height() / 3; ++r)
    for (int c = depth.width() / 3; c < 2 * depth.width() / 3; ++c) {
      if (depth.at(r, c) <= 0) continue;
      depth.at(r, c) = scene_->views[0].depth.at(r, c) * 1.1f;
      wrong.push_back(view0.pose.inverse().apply(view0.camera.unproject(MapPixelToImagePoint(r, c), depth.at(r, c))));
    }
  ASSERT_GT(wrong.size(), 1000u);
  colmap::WriteDepthMap(path, depth);

  StereoFusionOptions options;
  options.workspace_path = clean_ws;
  RunStereoFusion(options);
  options.workspace_path = ws;
  RunStereoFusion(options);
  const double footprint = Footprint();
  const auto clean = Evaluate(clean_ws + "/fused.ply", 2 * footprint);
  const auto noisy = Evaluate(ws + "/fused.ply", 2 * footprint);
  EXPECT_LT(noisy.accuracy_mean, clean.accuracy_mean * 1.2 + 0.02 * footprint);
  EXPECT_GT(noisy.scores[0].precision, 0.97);
  // No fused point sits on the wrong surface.
  const auto points = colmap::ReadFusedPly(ws + "/fused.ply");
  std::vector<Eigen::Vector3f> fused;
  for (const FusedPoint& p : points) fused.push_back(p.xyz);
  std::vector<Eigen::Vector3f> wrong_f;
  for (const auto& X : wrong) wrong_f.push_back(X.cast<float>());
  const std::vector<double> distances = eval::NearestDistances(fused, wrong_f);
  size_t hits = 0;
  for (double d : distances) hits += d < 0.25 * footprint ? 1 : 0;
  EXPECT_LT(hits, wrong.size() / 200) << hits << " of " << wrong.size() << " wrong points were fused";
}

TEST_F(StereoFusionTest, ColoursNormalsAndVisibilityFollowTheModel) {
  const std::string ws = dir_->path() + "/attributes";
  MakeWorkspaceFromSynth(SynthDir(), ws);
  // fusion.cfg in reverse order: visibility indices must still be positions in the model's image list.
  std::vector<std::string> names = colmap::ReadFusionConfig(ws + "/stereo/fusion.cfg");
  std::reverse(names.begin(), names.end());
  colmap::WriteFusionConfig(ws + "/stereo/fusion.cfg", names);
  StereoFusionOptions options;
  options.workspace_path = ws;
  RunStereoFusion(options);
  const colmap::Reconstruction model = colmap::ReadSparseModel(ws + "/sparse");
  const auto points = colmap::ReadFusedPly(ws + "/fused.ply");
  ASSERT_GT(points.size(), 1000u);
  size_t checked = 0, colour_ok = 0, normal_ok = 0, pairs = 0, pairs_seen = 0;
  for (size_t i = 0; i < points.size(); i += 7) {
    const FusedPoint& p = points[i];
    ASSERT_GE(p.visibility.size(), 2u);  // min_num_pixels 3, or 2 where only two views could see the point
    for (uint32_t index : p.visibility) {
      ASSERT_LT(index, model.images.size());
      const colmap::Image& image = model.images[index];
      // The view the index names sees the point at the depth its exact map has there.
      const auto& rendered = *std::find_if(scene_->views.begin(), scene_->views.end(),
                                           [&](const synth::RenderedView& r) { return r.view.name == image.name; });
      const Eigen::Vector3d X = image.pose.apply(p.xyz.cast<double>());
      const Eigen::Vector2i cr = ImagePointToMapPixel(rendered.view.camera.project(X));
      // The mean of the agreeing points may fall next to the pixel a view saw it at, across a silhouette.
      bool seen = false;
      for (int dr = -1; dr <= 1; ++dr)
        for (int dc = -1; dc <= 1; ++dc) {
          const int r = cr.y() + dr, c = cr.x() + dc;
          if (rendered.depth.InBounds(r, c)) seen |= std::abs(rendered.depth.at(r, c) - X.z()) < 0.03 * X.z();
        }
      ++pairs;
      pairs_seen += seen ? 1 : 0;
    }
    // Colour: the mean of the views' pixels, close to the first view's pixel.
    const auto& first = *std::find_if(scene_->views.begin(), scene_->views.end(), [&](const synth::RenderedView& r) {
      return r.view.name == model.images[p.visibility[0]].name;
    });
    const Eigen::Vector2d uv = first.view.camera.project(first.view.pose.apply(p.xyz.cast<double>()));
    // Fusion takes the colour of the image pixel with the map pixel's index, as COLMAP does.
    const Eigen::Vector2i nc = ImagePointToMapPixel(uv);
    const int c = std::clamp(nc.x(), 0, first.view.camera.width() - 1);
    const int r = std::clamp(nc.y(), 0, first.view.camera.height() - 1);
    const size_t offset = (static_cast<size_t>(r) * first.view.camera.width() + c) * 3;
    int diff = 0;
    for (int ch = 0; ch < 3; ++ch) diff = std::max(diff, std::abs(int(p.rgb[ch]) - int(first.rgb[offset + ch])));
    colour_ok += diff < 40 ? 1 : 0;
    const Eigen::Vector3f n_cam = first.normal.normal(r, c);
    const Eigen::Vector3d n_world = first.view.pose.R().transpose() * n_cam.cast<double>();
    normal_ok += n_world.dot(p.normal.cast<double>()) > std::cos(15 * M_PI / 180) ? 1 : 0;
    ++checked;
  }
  EXPECT_GT(static_cast<double>(pairs_seen) / pairs, 0.995) << pairs_seen << " of " << pairs;
  // The texture has sharp seams: a point averages a few views' pixels around it.
  EXPECT_GT(static_cast<double>(colour_ok) / checked, 0.9);
  EXPECT_GT(static_cast<double>(normal_ok) / checked, 0.9);
}

TEST_F(StereoFusionTest, CommandLineAndColmapAcceptTheWorkspace) {
  const std::string ws = dir_->path() + "/cli";
  MakeWorkspaceFromSynth(SynthDir(), ws);
  const std::string mvs2 = test::BuildPath("pipelines/mvs2");
  const auto ok = test::RunCommand(mvs2 + " stereo_fusion --workspace_path " + ws + " --StereoFusion.num_threads 2");
  ASSERT_EQ(ok.exit_code, 0) << ok.output;
  EXPECT_NE(ok.output.find("points from 8 images"), std::string::npos) << ok.output;
  EXPECT_FALSE(colmap::ReadFusedPly(ws + "/fused.ply").empty());
  // COLMAP's own fusion reads the same workspace.
  const auto colmap_run = test::RunCommand("QT_QPA_PLATFORM=offscreen colmap stereo_fusion --workspace_path " + ws +
                                           " --output_path " + ws + "/colmap.ply");
  ASSERT_EQ(colmap_run.exit_code, 0) << colmap_run.output;
  EXPECT_FALSE(colmap::ReadFusedPly(ws + "/colmap.ply").empty());
  // The switches of the adaptive view count and of the flat-clipped filter are accepted; a bad value is named.
  const auto off = test::RunCommand(mvs2 + " stereo_fusion --workspace_path " + ws + " --output_path " + ws +
                                    "/off.ply --StereoFusion.adaptive_min_num_pixels 0 --StereoFusion.skip_clipped_margin 0"
                                    " --StereoFusion.skip_flat_std 0");
  ASSERT_EQ(off.exit_code, 0) << off.output;
  EXPECT_FALSE(colmap::ReadFusedPly(ws + "/off.ply").empty());
  const auto bad_margin = test::RunCommand(mvs2 + " stereo_fusion --workspace_path " + ws +
                                           " --StereoFusion.skip_clipped_margin 200");
  EXPECT_NE(bad_margin.exit_code, 0);
  EXPECT_NE(bad_margin.output.find("skip_clipped_margin must be in [0, 128)"), std::string::npos) << bad_margin.output;
  // Bad input: one line naming the problem, non-zero exit.
  const auto missing = test::RunCommand(mvs2 + " stereo_fusion --workspace_path " + ws + "/nope");
  EXPECT_NE(missing.exit_code, 0);
  EXPECT_NE(missing.output.find("nope: the workspace folder does not exist"), std::string::npos) << missing.output;
  const auto bad_type = test::RunCommand(mvs2 + " stereo_fusion --workspace_path " + ws + " --input_type raw");
  EXPECT_NE(bad_type.exit_code, 0);
  EXPECT_NE(bad_type.output.find("--input_type must be geometric or photometric"), std::string::npos);
  fs::remove_all(ws + "/stereo/depth_maps");
  fs::create_directories(ws + "/stereo/depth_maps");
  const auto no_maps = test::RunCommand(mvs2 + " stereo_fusion --workspace_path " + ws);
  EXPECT_NE(no_maps.exit_code, 0);
  EXPECT_NE(no_maps.output.find("no image has a geometric depth map"), std::string::npos) << no_maps.output;
}

// Tiles fused at once by the real command and merged give the one-process cloud byte for byte: the same points,
// in the same order, with the same visibility. Noisy maps with outliers, so that which pixels earlier points took
// matters along the tiles' faces.
TEST_F(StereoFusionTest, TilesMergeIntoTheOneProcessCloud) {
  const std::string ws = dir_->path() + "/tiles";
  MapPerturbation noisy;
  noisy.relative_noise = 0.002;
  noisy.outlier_fraction = 0.05;
  MakeWorkspaceFromSynth(SynthDir(), ws, noisy);
  const std::string mvs2 = test::BuildPath("pipelines/mvs2") + " ";
  const std::string fuse = mvs2 + "stereo_fusion --workspace_path " + ws + " --StereoFusion.num_threads 1";
  const auto whole = test::RunCommand(fuse + " --output_path " + ws + "/whole.ply 2>&1");
  ASSERT_EQ(whole.exit_code, 0) << whole.output;
  const std::string expected_ply = ReadFile(ws + "/whole.ply"), expected_vis = ReadFile(ws + "/whole.ply.vis");
  ASSERT_GT(colmap::ReadFusedPly(ws + "/whole.ply").size(), 10000u);

  for (const int n : {4, 3}) {
    // Two tiles at a time, as an array job runs them.
    std::string command;
    for (int i = 1; i <= n; ++i) {
      command += "(" + fuse + " --tile " + std::to_string(i) + "/" + std::to_string(n) + " > " + ws + "/tile" +
                 std::to_string(i) + ".log 2>&1 || echo FAILED " + std::to_string(i) + ") " + (i % 2 ? "& " : "; wait; ");
    }
    const auto tiles = test::RunCommand(command + "wait; cat " + ws + "/tile*.log");
    ASSERT_EQ(tiles.exit_code, 0) << tiles.output;
    ASSERT_EQ(tiles.output.find("FAILED"), std::string::npos) << tiles.output;
    EXPECT_NE(tiles.output.find("points of the overlap left to their tiles"), std::string::npos) << tiles.output;
    size_t tile_points = 0;
    for (int i = 1; i <= n; ++i) {
      const size_t points = colmap::ReadFusedPly(TilePlyPath(ws, i, n)).size();
      EXPECT_GT(points, 0u) << "tile " << i << "/" << n;  // the partition cuts the scene, not its empty sides
      tile_points += points;
    }
    const auto merge = test::RunCommand(mvs2 + "merge_fusion --workspace_path " + ws + " --num_tiles " +
                                        std::to_string(n) + " --output_path " + ws + "/merged.ply 2>&1");
    ASSERT_EQ(merge.exit_code, 0) << merge.output;
    EXPECT_EQ(colmap::ReadFusedPly(ws + "/merged.ply").size(), tile_points) << merge.output;
    EXPECT_TRUE(ReadFile(ws + "/merged.ply") == expected_ply) << n << " tiles: the merged cloud differs";
    EXPECT_TRUE(ReadFile(ws + "/merged.ply.vis") == expected_vis) << n << " tiles: the merged visibility differs";
  }

  // Two partitions side by side need --num_tiles; a missing tile, and tiles of other options, are one line each.
  const auto ambiguous = test::RunCommand(mvs2 + "merge_fusion --workspace_path " + ws + " 2>&1");
  EXPECT_NE(ambiguous.exit_code, 0);
  EXPECT_NE(ambiguous.output.find("tiles of 2 partitions"), std::string::npos) << ambiguous.output;
  fs::remove(TilePlyPath(ws, 2, 3) + ".tile");
  const auto missing = test::RunCommand(mvs2 + "merge_fusion --workspace_path " + ws + " --num_tiles 3 2>&1");
  EXPECT_NE(missing.exit_code, 0);
  EXPECT_NE(missing.output.find(TilePlyPath(ws, 2, 3) + ".tile: missing"), std::string::npos) << missing.output;
  const auto other = test::RunCommand(fuse + " --tile 2/3 --StereoFusion.max_reproj_error 1.5 2>&1");
  ASSERT_EQ(other.exit_code, 0) << other.output;
  const auto mixed = test::RunCommand(mvs2 + "merge_fusion --workspace_path " + ws + " --num_tiles 3 2>&1");
  EXPECT_NE(mixed.exit_code, 0);
  EXPECT_NE(mixed.output.find("from another partition, options or set of images than tile 1"), std::string::npos)
      << mixed.output;
  const auto bad = test::RunCommand(fuse + " --tile 4/3 2>&1");
  EXPECT_NE(bad.exit_code, 0);
  EXPECT_NE(bad.output.find("--tile must be I/N with 1 <= I <= N"), std::string::npos) << bad.output;
  const auto filtered = test::RunCommand(fuse + " --tile 1/3 --StereoFusion.voxel_size 0.01 2>&1");
  EXPECT_NE(filtered.exit_code, 0);
  EXPECT_NE(filtered.output.find("run at mvs2 merge_fusion"), std::string::npos) << filtered.output;
}

// A tile skips the views that cannot see its region, and fuses no more than its share of the pixels.
TEST_F(StereoFusionTest, ATileLoadsOnlyTheViewsThatSeeIt) {
  const std::string ws = dir_->path() + "/tile_views";
  MakeWorkspaceFromSynth(SynthDir(), ws);
  StereoFusionOptions options;
  options.workspace_path = ws;
  options.fusion.num_threads = 1;
  options.output_path = ws + "/whole.ply";
  const StereoFusionSummary whole = RunStereoFusion(options);
  options.num_tiles = 8;
  size_t points = 0, outside = 0;  // ring cameras all see every tile: nothing to skip here
  for (int i = 1; i <= 8; ++i) {
    options.tile_index = i;
    options.output_path = "";
    const StereoFusionSummary tile = RunStereoFusion(options);
    EXPECT_TRUE(tile.tile.active);
    EXPECT_LT(tile.stats.num_fused_pixels, whole.stats.num_fused_pixels) << "tile " << i;
    points += tile.num_points;
    outside += tile.stats.num_views_outside_tile;
  }
  EXPECT_EQ(points, whole.num_points);
  // Every camera of this ring sees the whole box; a tile high above the scene is outside every view.
  options.num_tiles = 0;
  options.tile_index = 0;
  options.output_path = ws + "/above.ply";
  options.fusion.tile.active = true;
  options.fusion.tile.core_min = options.fusion.tile.region_min = Eigen::Vector3d(-1, -1, 1000);
  options.fusion.tile.core_max = options.fusion.tile.region_max = Eigen::Vector3d(1, 1, 1001);
  const StereoFusionSummary above = RunStereoFusion(options);
  EXPECT_EQ(above.stats.num_views_outside_tile, 8u);
  EXPECT_EQ(above.stats.num_map_loads, 0u);
  EXPECT_EQ(above.num_points, 0u);
  (void)outside;
}

TEST(TilePartition, CutsTheLongestAxesAndCoversSpace) {
  std::vector<Eigen::Vector3d> points;
  for (int i = 0; i <= 100; ++i) points.emplace_back(4.0 * i / 100, 1.0 * i / 100, 0.5);
  const TilePartition partition = MakeTilePartition(points, 6);
  EXPECT_EQ(partition.dims[0], 6);  // 3 then 2, both to x: its cells stay the longest
  EXPECT_EQ(partition.dims[1] * partition.dims[2], 1);
  // Every point of space in exactly one core; the faces between cores are shared exactly.
  for (const Eigen::Vector3d& p : {Eigen::Vector3d(-100, 0, 0), Eigen::Vector3d(0.04 + 3.92 / 6, 0.5, 9),
                                   Eigen::Vector3d(1e9, -1e9, 0), Eigen::Vector3d(2.0, 0.3, 0.5)}) {
    int owners = 0;
    for (int i = 1; i <= 6; ++i) owners += partition.Tile(i, 0.0).InCore(p) ? 1 : 0;
    EXPECT_EQ(owners, 1) << p.transpose();
  }
  const fusion::FusionTile tile = partition.Tile(2, 0.25);
  EXPECT_DOUBLE_EQ(tile.region_min.x(), tile.core_min.x() - 0.25);
  EXPECT_TRUE(std::isinf(tile.core_min.y()) && std::isinf(tile.core_max.z()));
  EXPECT_EQ(ParseTile("3/8"), std::make_pair(3, 8));
  EXPECT_THROW(ParseTile("0/8"), Error);
  EXPECT_THROW(ParseTile("3/"), Error);
  EXPECT_THROW(ParseTile("3-8"), Error);
}

}  // namespace
}  // namespace mvs2
