#include "pipelines/pipeline/presets.h"

#include <gtest/gtest.h>

#include "core/error.h"

namespace mvs2 {
namespace {

// The presets mean what their names say: each one spends at least as much as the one below it on every knob of
// the depth stage, and more on some (docs/BENCHMARKS.md, "Quality": high >= default >= fast in F-score).
TEST(QualityPresetTest, EachPresetSpendsAtLeastAsMuchAsTheOneBelowIt) {
  const QualityPreset fast = GetQualityPreset("fast");
  const QualityPreset normal = GetQualityPreset("default");
  const QualityPreset high = GetQualityPreset("high");
  const auto at_least = [](const QualityPreset& more, const QualityPreset& less) {
    EXPECT_GE(more.max_image_size, less.max_image_size) << more.name << " against " << less.name;
    EXPECT_GE(more.num_depths, less.num_depths) << more.name << " against " << less.name;
    EXPECT_GE(more.refine_views, less.refine_views) << more.name << " against " << less.name;
    EXPECT_GE(more.refine_wide, less.refine_wide) << more.name << " against " << less.name;
    EXPECT_GE(more.refine_propagation, less.refine_propagation) << more.name << " against " << less.name;
    EXPECT_GE(more.refine_fallback_views, less.refine_fallback_views) << more.name << " against " << less.name;
    EXPECT_GE(more.refine_perturb, less.refine_perturb) << more.name << " against " << less.name;
    EXPECT_GT(more.refine_wide + more.refine_propagation + more.num_depths,
              less.refine_wide + less.refine_propagation + less.num_depths)
        << more.name << " against " << less.name;
  };
  at_least(normal, fast);
  at_least(high, normal);
  // Every preset refines and propagates, with the bilateral score, and filters against every neighbour; the
  // fusion is the same in all three.
  for (const QualityPreset& p : {fast, normal, high}) {
    EXPECT_GT(p.refine_views, 0) << p.name;
    EXPECT_GT(p.refine_propagation, 0) << p.name;
    EXPECT_EQ(p.refine_bilateral, normal.refine_bilateral) << p.name;
    EXPECT_GT(p.refine_bilateral, 0.0) << p.name;
    EXPECT_EQ(p.filter_views, -1) << p.name;
    EXPECT_EQ(p.fusion.min_num_pixels, normal.fusion.min_num_pixels) << p.name;
    EXPECT_EQ(p.fusion.max_normal_error, normal.fusion.max_normal_error) << p.name;
    EXPECT_EQ(p.fusion.two_view_min_confidence, normal.fusion.two_view_min_confidence) << p.name;
  }
}

TEST(QualityPresetTest, AnUnknownNameIsAnError) {
  EXPECT_THROW(GetQualityPreset("best"), Error);
  EXPECT_THROW(GetQualityPreset(""), Error);
  EXPECT_EQ(GetQualityPreset("high").name, "high");
}

}  // namespace
}  // namespace mvs2
