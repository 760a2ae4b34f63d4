// COLMAP's own SIFT and mapper register every view of the default synthetic scene from its raw images: what
// makes the demo work from photos alone, with cameras that agree with the exact ones.
#include <algorithm>

#include <gtest/gtest.h>

#include "colmap_plugin/alignment.h"
#include "colmap_plugin/colmap_runner.h"
#include "colmap_plugin/sparse_model.h"
#include "pipelines/synth/render.h"
#include "pipelines/synth/writer.h"
#include "tests/test_util.h"

namespace mvs2 {
namespace {

TEST(SynthSfm, ColmapRegistersEveryViewOfTheDefaultScene) {
  synth::SynthOptions options;  // the demo scene: objects, ring, 16 views, 640x480
  options.num_gt_points = 1000;  // SfM needs only the images
  options.occlusion_neighbors = 0;
  options.verbose = false;
  const synth::SynthResult scene = synth::RenderScene(options);
  test::TempDir dir;
  synth::WriteSynthScene(scene, dir / "scene");

  colmap::SfmOptions sfm;
  sfm.num_threads = 2;
  const colmap::SfmResult result = colmap::RunSfm(dir / "scene/images", dir / "ws", sfm);
  std::cout << colmap::FormatSfmResult(result) << std::endl;
  EXPECT_EQ(result.registered_images.size(), 16u);
  EXPECT_TRUE(result.dropped_images.empty());

  // Camera centres after a similarity alignment, against the exact ring (radius ~5 scene units).
  const colmap::Reconstruction model = colmap::ReadSparseModel(result.model_path);
  std::vector<Eigen::Vector3d> source, target;
  double diameter = 0;
  for (const colmap::Image& image : model.images) {
    const auto exact = std::find_if(scene.views.begin(), scene.views.end(),
                                    [&](const synth::RenderedView& v) { return v.view.name == image.name; });
    ASSERT_NE(exact, scene.views.end()) << image.name;
    source.push_back(image.pose.center());
    target.push_back(exact->view.pose.center());
  }
  for (const auto& a : target)
    for (const auto& b : target) diameter = std::max(diameter, (a - b).norm());
  const colmap::AlignmentResult alignment = colmap::AlignSimilarity(source, target);
  EXPECT_LT(alignment.max_error, 0.002 * diameter) << "rms " << alignment.rms_error << " on a ring of " << diameter;
}

}  // namespace
}  // namespace mvs2
