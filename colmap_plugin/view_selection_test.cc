#include "colmap_plugin/view_selection.h"

#include <cmath>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "colmap_plugin/testing.h"
#include "core/error.h"
#include "core/file_io.h"
#include "tests/test_util.h"

namespace mvs2 {
namespace colmap {
namespace {

using ::testing::AllOf;
using ::testing::HasSubstr;
using ::testing::ThrowsMessage;

TEST(ViewSelectionTest, TriangulationAngleScoreIsMvsnetPrior) {
  const ViewSelectionOptions options;
  EXPECT_DOUBLE_EQ(TriangulationAngleScore(5.0, options), 1.0);
  // One sigma below (1 degree) and one sigma above (10 degrees) both give exp(-1/2).
  EXPECT_NEAR(TriangulationAngleScore(4.0, options), std::exp(-0.5), 1e-12);
  EXPECT_NEAR(TriangulationAngleScore(15.0, options), std::exp(-0.5), 1e-12);
  EXPECT_NEAR(TriangulationAngleScore(25.0, options), std::exp(-2.0), 1e-12);
  EXPECT_LT(TriangulationAngleScore(2.0, options), TriangulationAngleScore(10.0, options));
}

TEST(ViewSelectionTest, RingNeighboursAreTheAdjacentViews) {
  // 36 views 10 degrees apart: the triangulation angle at the centre grows with the ring distance, so the
  // ranking must follow it: +-1 first, then +-2, ...
  testing::RingSceneOptions scene;
  scene.num_images = 36;
  scene.num_points = 300;
  scene.height_above = 0.0;
  scene.point_radius = 0.1;
  const Reconstruction model = testing::MakeRingScene(scene);
  ViewSelectionOptions options;
  options.num_neighbors = 4;
  options.min_score = 0.0;
  const auto selected = SelectViews(model, options);
  ASSERT_EQ(selected.size(), 36u);
  for (int i = 0; i < 36; ++i) {
    SCOPED_TRACE(model.images[i].name);
    ASSERT_EQ(selected[i].size(), 4u);
    auto ring_distance = [&](int j) { return std::min((j - i + 36) % 36, (i - j + 36) % 36); };
    EXPECT_EQ(ring_distance(selected[i][0].image), 1);
    EXPECT_EQ(ring_distance(selected[i][1].image), 1);
    EXPECT_EQ(ring_distance(selected[i][2].image), 2);
    EXPECT_EQ(ring_distance(selected[i][3].image), 2);
    EXPECT_GT(selected[i][0].num_shared_points, 100);
    for (size_t k = 1; k < selected[i].size(); ++k) EXPECT_GE(selected[i][k - 1].score, selected[i][k].score);
  }
  // The score is the sum of G over shared points: check one pair by hand.
  const Eigen::Vector3d c0 = model.images[0].pose.center(), c1 = model.images[1].pose.center();
  double expected = 0.0;
  for (const Point3D& point : model.points3D) {
    bool in0 = false, in1 = false;
    for (const TrackElement& e : point.track) {
      in0 = in0 || e.image_id == model.images[0].image_id;
      in1 = in1 || e.image_id == model.images[1].image_id;
    }
    if (!in0 || !in1) continue;
    const double cosine = (c0 - point.xyz).normalized().dot((c1 - point.xyz).normalized());
    expected += TriangulationAngleScore(std::acos(std::clamp(cosine, -1.0, 1.0)) * 180 / M_PI, options);
  }
  const auto all = ScoreViewPairs(model, options);
  for (const ViewNeighbor& n : all[0]) {
    if (n.image == 1) {
      EXPECT_NEAR(n.score, expected, 1e-9 * expected);
    }
  }
}

TEST(ViewSelectionTest, MinScoreAndTopK) {
  testing::RingSceneOptions scene;
  scene.num_images = 12;  // 30 degrees apart: adjacent pairs score exp(-25^2/200) per point
  const Reconstruction model = testing::MakeRingScene(scene);
  ViewSelectionOptions options;
  options.num_neighbors = 3;
  options.min_score = 0.0;
  const auto loose = SelectViews(model, options);
  for (const auto& list : loose) EXPECT_EQ(list.size(), 3u);
  // A threshold between the adjacent score and the next one keeps exactly the two adjacent views.
  const auto all = ScoreViewPairs(model, options);
  const double adjacent = all[0][1].score, next = all[0][2].score;
  ASSERT_GT(adjacent, next);
  options.min_score = 0.5 * (adjacent + next);
  const auto strict = SelectViews(model, options);
  EXPECT_EQ(strict[0].size(), 2u);
  for (const ViewNeighbor& n : strict[0]) EXPECT_GE(n.score, options.min_score);
  options.min_score = 1e9;
  const auto none = SelectViews(model, options);
  std::vector<std::string> skipped;
  EXPECT_TRUE(ToPatchMatchEntries(model, none, &skipped).empty());
  EXPECT_EQ(skipped.size(), 12u);
  options.num_neighbors = 0;
  EXPECT_THAT([&] { SelectViews(model, options); }, ThrowsMessage<Error>(HasSubstr("num_neighbors")));
}

TEST(ViewSelectionTest, PatchMatchConfigWrittenAndReadBack) {
  testing::RingSceneOptions scene;
  scene.num_images = 10;
  const Reconstruction model = testing::MakeRingScene(scene);
  ViewSelectionOptions options;
  options.num_neighbors = 4;
  options.min_score = 0.0;
  const auto selected = SelectViews(model, options);
  test::TempDir dir;
  const std::string path = dir / "stereo/patch-match.cfg";
  CreateDirectories(dir / "stereo");
  WritePatchMatchConfig(path, ToPatchMatchEntries(model, selected));
  const auto back = NeighborsFromPatchMatchConfig(model, ReadPatchMatchConfig(path), options, path);
  ASSERT_EQ(back.size(), selected.size());
  for (size_t i = 0; i < back.size(); ++i) {
    ASSERT_EQ(back[i].size(), selected[i].size());
    for (size_t k = 0; k < back[i].size(); ++k) EXPECT_EQ(back[i][k], selected[i][k].image);
  }
  // A user's file: explicit, __auto__ and __all__ entries.
  WriteTextFileAtomic(path, "view_000.png\nview_005.png, view_003.png\nview_001.png\n__auto__, 2\nview_002.png\n__all__\n");
  const auto user = NeighborsFromPatchMatchConfig(model, ReadPatchMatchConfig(path), options, path);
  EXPECT_EQ(user[0], (std::vector<int>{5, 3}));
  EXPECT_EQ(user[1], (std::vector<int>{selected[1][0].image, selected[1][1].image}));
  EXPECT_EQ(user[2].size(), 9u);
  EXPECT_TRUE(user[4].empty());
  WriteTextFileAtomic(path, "view_000.png\nnope.png\n");
  EXPECT_THAT([&] { NeighborsFromPatchMatchConfig(model, ReadPatchMatchConfig(path), options, path); },
              ThrowsMessage<Error>(AllOf(HasSubstr("patch-match.cfg"), HasSubstr("'nope.png'"))));
  WriteTextFileAtomic(path, "view_000.png\nview_000.png\n");
  EXPECT_THAT([&] { NeighborsFromPatchMatchConfig(model, ReadPatchMatchConfig(path), options, path); },
              ThrowsMessage<Error>(HasSubstr("its own source")));
}

TEST(ViewSelectionTest, MakeViewSetCombinesRangesAndNeighbours) {
  testing::RingSceneOptions scene;
  scene.num_images = 9;
  const Reconstruction model = testing::MakeRingScene(scene);
  ViewSelectionOptions options;
  options.num_neighbors = 2;
  options.min_score = 0;
  const auto selected = SelectViews(model, options);
  const ViewSet views = MakeViewSet(model, NeighborIndices(selected), DepthRangeOptions());
  ASSERT_EQ(views.size(), 9u);
  const std::vector<DepthRange> ranges = ComputeDepthRanges(model, DepthRangeOptions());
  for (size_t i = 0; i < views.size(); ++i) {
    EXPECT_EQ(views[i].name, model.images[i].name);
    EXPECT_EQ(views[i].depth_min, ranges[i].depth_min);
    EXPECT_EQ(views[i].neighbors, (std::vector<int>{selected[i][0].image, selected[i][1].image}));
  }
  std::vector<std::vector<int>> self(9);
  self[3] = {3};
  EXPECT_THAT([&] { MakeViewSet(model, self, DepthRangeOptions()); },
              ThrowsMessage<Error>(HasSubstr("invalid neighbour index 3")));
}

}  // namespace
}  // namespace colmap
}  // namespace mvs2
