// What COLMAP's patch_match_stereo options come to (ResolvePatchMatchStereoOptions), without running anything.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/error.h"
#include "pipelines/patch_match_stereo/patch_match_stereo.h"

namespace mvs2 {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;
using ::testing::ThrowsMessage;

PatchMatchStereoOptions Options() {
  PatchMatchStereoOptions options;
  options.workspace_path = "ws";
  return options;
}

void ExpectInvalid(const PatchMatchStereoOptions& options, const std::string& part) {
  EXPECT_THAT([&] { ResolvePatchMatchStereoOptions(options); }, ThrowsMessage<Error>(HasSubstr(part)));
}

TEST(ColmapOptionsTest, WithoutThemTheRunIsAsBefore) {
  const PatchMatchStereoSettings settings = ResolvePatchMatchStereoOptions(Options());
  EXPECT_EQ(settings.device, "cpu");
  EXPECT_EQ(settings.memory_budget_gb, kDefaultMemoryBudgetGb);
  const network::ConsistencyOptions plain;
  EXPECT_EQ(settings.consistency.min_consistent_views, plain.min_consistent_views);
  EXPECT_EQ(settings.consistency.pixel_tau, plain.pixel_tau);
  EXPECT_EQ(settings.consistency.depth_tau, plain.depth_tau);
  EXPECT_EQ(settings.consistency.min_triangulation_angle_deg, 0.0);
  EXPECT_EQ(settings.depth_min, 0.0);
  EXPECT_FALSE(settings.adapt_seed.has_value());
  EXPECT_TRUE(settings.warnings.empty());
}

TEST(ColmapOptionsTest, GpuIndexPicksTheDevice) {
  PatchMatchStereoOptions options = Options();
  options.device = "cuda";
  options.colmap.gpu_index = "-1";
  EXPECT_EQ(ResolvePatchMatchStereoOptions(options).device, "cuda");
  options.colmap.gpu_index = "1";
  EXPECT_EQ(ResolvePatchMatchStereoOptions(options).device, "cuda:1");
  EXPECT_TRUE(ResolvePatchMatchStereoOptions(options).warnings.empty());
  options.colmap.gpu_index = "2, 0,1";
  const PatchMatchStereoSettings list = ResolvePatchMatchStereoOptions(options);
  EXPECT_EQ(list.device, "cuda:2");
  EXPECT_THAT(list.warnings, ElementsAre("--PatchMatchStereo.gpu_index 2, 0,1: the network runs on one device, "
                                         "cuda:2 (the first of the list)"));
  for (const char* bad : {"", "x", "1.5", "-2", "0,,1", "0;1"}) {
    options.colmap.gpu_index = bad;
    ExpectInvalid(options, "--PatchMatchStereo.gpu_index must be -1, a GPU index or a comma-separated list");
  }
}

TEST(ColmapOptionsTest, CacheSizeIsTheMemoryBudgetUnlessTheBudgetIsGiven) {
  PatchMatchStereoOptions options = Options();
  options.colmap.cache_size = 32.0;
  EXPECT_EQ(ResolvePatchMatchStereoOptions(options).memory_budget_gb, 32.0);
  EXPECT_TRUE(ResolvePatchMatchStereoOptions(options).warnings.empty());
  options.memory_budget_gb = 2.5;
  const PatchMatchStereoSettings both = ResolvePatchMatchStereoOptions(options);
  EXPECT_EQ(both.memory_budget_gb, 2.5);
  EXPECT_THAT(both.warnings,
              ElementsAre("--PatchMatchStereo.cache_size 32 ignored: --memory_budget_gb 2.5 is given and wins"));
  options.memory_budget_gb.reset();
  options.colmap.cache_size = 0.0;
  ExpectInvalid(options, "--PatchMatchStereo.cache_size must be positive (GB), got 0");
}

TEST(ColmapOptionsTest, FilterOptionsBecomeTheGeometricCheck) {
  PatchMatchStereoOptions options = Options();
  options.colmap.filter = true;
  options.colmap.filter_min_num_consistent = 3;
  options.colmap.filter_geom_consistency_max_cost = 2.0;
  options.colmap.filter_min_triangulation_angle = 3.0;
  PatchMatchStereoSettings settings = ResolvePatchMatchStereoOptions(options);
  EXPECT_EQ(settings.consistency.min_consistent_views, 3);
  EXPECT_EQ(settings.consistency.pixel_tau, 2.0);
  EXPECT_EQ(settings.consistency.min_triangulation_angle_deg, 3.0);
  EXPECT_EQ(settings.consistency.depth_tau, network::ConsistencyOptions().depth_tau);
  EXPECT_TRUE(settings.warnings.empty());
  // filter = false: nothing is filtered, whatever the count asks.
  options.colmap.filter = false;
  EXPECT_EQ(ResolvePatchMatchStereoOptions(options).consistency.min_consistent_views, 0);
  // Without the geometric pass they have nothing to act on: one warning each.
  options.colmap.filter = true;
  options.colmap.write_consistency_graph = true;
  options.geom_consistency = false;
  settings = ResolvePatchMatchStereoOptions(options);
  ASSERT_EQ(settings.warnings.size(), 5u);
  EXPECT_EQ(settings.warnings[0], "--PatchMatchStereo.filter applies to the geometric pass, which "
                                  "--PatchMatchStereo.geom_consistency false turns off: ignored (the photometric "
                                  "maps are not filtered)");
  EXPECT_THAT(settings.warnings[4], HasSubstr("--PatchMatchStereo.write_consistency_graph needs the geometric pass"));
  options.geom_consistency = true;
  options.colmap.filter_geom_consistency_max_cost = 0.0;
  ExpectInvalid(options, "--PatchMatchStereo.filter_geom_consistency_max_cost must be positive (pixels), got 0");
  options.colmap.filter_geom_consistency_max_cost.reset();
  options.colmap.filter_min_num_consistent = -1;
  ExpectInvalid(options, "--PatchMatchStereo.filter_min_num_consistent must not be negative, got -1");
  options.colmap.filter_min_num_consistent.reset();
  options.colmap.filter_min_triangulation_angle = 200.0;
  ExpectInvalid(options, "--PatchMatchStereo.filter_min_triangulation_angle must be in [0, 180] degrees, got 200");
}

TEST(ColmapOptionsTest, DepthRangeNeedsBothBoundsOrNeither) {
  PatchMatchStereoOptions options = Options();
  options.colmap.depth_min = -1.0;
  options.colmap.depth_max = -1.0;
  EXPECT_EQ(ResolvePatchMatchStereoOptions(options).depth_min, 0.0);
  options.colmap.depth_min = 0.5;
  options.colmap.depth_max = 10.0;
  const PatchMatchStereoSettings settings = ResolvePatchMatchStereoOptions(options);
  EXPECT_EQ(settings.depth_min, 0.5);
  EXPECT_EQ(settings.depth_max, 10.0);
  const std::string message = "--PatchMatchStereo.depth_min and --PatchMatchStereo.depth_max must both be positive "
                              "with depth_min < depth_max, or both -1 (the sparse model's ranges), got ";
  options.colmap.depth_max.reset();
  ExpectInvalid(options, message + "0.5 and -1");
  options.colmap.depth_min = 10.0;
  options.colmap.depth_max = 5.0;
  ExpectInvalid(options, message + "10 and 5");
  options.colmap.depth_min = 0.0;
  ExpectInvalid(options, message + "0 and 5");
}

TEST(ColmapOptionsTest, PatchMatchParametersGiveOneWarningEach) {
  PatchMatchStereoOptions options = Options();
  options.colmap.ignored = {"PatchMatchStereo.window_radius", "PatchMatchStereo.filter_min_ncc"};
  options.colmap.pmvs_option_name = "option-all";
  options.colmap.random_seed = 7;
  options.workspace_format = "colmap";  // COLMAP lower-cases it
  const PatchMatchStereoSettings settings = ResolvePatchMatchStereoOptions(options);
  EXPECT_THAT(settings.warnings,
              ElementsAre("--pmvs_option_name option-all applies to --workspace_format PMVS only (not supported), "
                          "ignored",
                          "--PatchMatchStereo.window_radius does not apply to the network (COLMAP's patch-match "
                          "parameter), ignored",
                          "--PatchMatchStereo.filter_min_ncc does not apply to the network (COLMAP's patch-match "
                          "parameter), ignored"));
  EXPECT_EQ(settings.adapt_seed, 7u);
  options.colmap.random_seed = -1;
  ExpectInvalid(options, "--random_seed must not be negative, got -1");
  options.colmap.random_seed.reset();
  options.workspace_format = "PMVS";
  ExpectInvalid(options, "only --workspace_format COLMAP is supported, got 'PMVS'");
}

}  // namespace
}  // namespace mvs2
