#include "pipelines/stereo_fusion/stereo_fusion.h"

#include <filesystem>

#include <gtest/gtest.h>

#include "colmap_plugin/dense_io.h"
#include "colmap_plugin/sparse_model.h"
#include "core/depth_geometry.h"
#include "core/error.h"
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

}  // namespace
}  // namespace mvs2
