#include "pipelines/pipeline/memory_plan.h"

#include <filesystem>

#include <gtest/gtest.h>

#include "core/error.h"
#include "core/file_io.h"
#include "tests/test_util.h"

namespace fs = std::filesystem;

namespace mvs2 {
namespace pipeline {
namespace {

constexpr double kGb = 1024.0 * 1024.0 * 1024.0;

TEST(MemoryPlanTest, TheBudgetIsMaxMemoryElseMemAvailableElseATighterCgroup) {
  test::TempDir tmp;
  WriteTextFileAtomic(tmp / "meminfo", "MemTotal:       24000000 kB\nMemAvailable:    8388608 kB\n");
  EXPECT_DOUBLE_EQ(GetMemoryBudget(2.5, tmp / "meminfo").gb, 2.5);
  EXPECT_EQ(GetMemoryBudget(2.5, tmp / "meminfo").source, "--max_memory");
  // No cgroup file: MemAvailable.
  MemoryBudget budget = GetMemoryBudget(std::nullopt, tmp / "meminfo", tmp / "no-cgroup", tmp / "root");
  EXPECT_DOUBLE_EQ(budget.gb, 8.0);
  EXPECT_NE(budget.source.find("MemAvailable"), std::string::npos);
  // cgroup v2: 3 GB limit on a parent, 1 GB used there; the leaf says "max".
  fs::create_directories(tmp / "root/a/b");
  WriteTextFileAtomic(tmp / "cgroup", "0::/a/b\n");
  WriteTextFileAtomic(tmp / "root/a/b/memory.max", "max\n");
  WriteTextFileAtomic(tmp / "root/a/memory.max", std::to_string(static_cast<long long>(3 * kGb)) + "\n");
  WriteTextFileAtomic(tmp / "root/a/memory.current", std::to_string(static_cast<long long>(1 * kGb)) + "\n");
  budget = GetMemoryBudget(std::nullopt, tmp / "meminfo", tmp / "cgroup", tmp / "root");
  EXPECT_DOUBLE_EQ(budget.gb, 2.0);
  EXPECT_NE(budget.source.find("cgroup"), std::string::npos);
  // A looser cgroup leaves MemAvailable.
  WriteTextFileAtomic(tmp / "root/a/memory.max", std::to_string(static_cast<long long>(64 * kGb)) + "\n");
  EXPECT_DOUBLE_EQ(GetMemoryBudget(std::nullopt, tmp / "meminfo", tmp / "cgroup", tmp / "root").gb, 8.0);
  // cgroup v1.
  fs::create_directories(tmp / "v1/memory/job");
  WriteTextFileAtomic(tmp / "cgroup1", "4:cpu,cpuacct:/job\n3:memory:/job\n");
  WriteTextFileAtomic(tmp / "v1/memory/job/memory.limit_in_bytes", std::to_string(static_cast<long long>(kGb)) + "\n");
  WriteTextFileAtomic(tmp / "v1/memory/job/memory.usage_in_bytes", "0\n");
  EXPECT_DOUBLE_EQ(GetMemoryBudget(std::nullopt, tmp / "meminfo", tmp / "cgroup1", tmp / "v1").gb, 1.0);
}

TEST(MemoryPlanTest, BadBudgetsAndUnreadableMeminfoAreErrors) {
  test::TempDir tmp;
  EXPECT_THROW(GetMemoryBudget(0.0), Error);
  EXPECT_THROW(GetMemoryBudget(-1.0), Error);
  EXPECT_THROW(GetMemoryBudget(std::nullopt, tmp / "missing"), Error);
  WriteTextFileAtomic(tmp / "meminfo", "MemTotal: 1 kB\n");
  try {
    GetMemoryBudget(std::nullopt, tmp / "meminfo");
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("MemAvailable"), std::string::npos) << e.what();
  }
}

SceneSize Ring(int images) {
  SceneSize scene;
  scene.num_images = images;
  scene.pixels = 1600.0 * 1200.0;
  scene.images_file_bytes = images * 5000.0 * 24.0;
  scene.points_file_bytes = images * 2000.0 * 60.0;
  scene.num_depths = 96;
  scene.refine_views = 2;
  scene.refine_wide = 48;
  scene.min_num_pixels = 3;
  return scene;
}

TEST(MemoryPlanTest, AScenesThatFitRunsInOneProcessAndOneThatDoesNotIsCut) {
  const SceneSize scene = Ring(1000);
  const double depth = DepthMemoryGb(scene, 1000), fusion = FusionMemoryGb(scene, 1);
  // More images need more; a chunk and a tile need less than the whole scene.
  EXPECT_GT(depth, DepthMemoryGb(Ring(100), 100));
  EXPECT_GT(fusion, FusionMemoryGb(Ring(100), 1));
  EXPECT_LT(DepthMemoryGb(scene, 100), depth);
  EXPECT_LT(FusionMemoryGb(scene, 8), fusion);

  const MemoryPlan roomy = PlanMemory(scene, {1000.0, "test"});
  EXPECT_FALSE(roomy.depth_chunked());
  EXPECT_FALSE(roomy.fusion_tiled());
  EXPECT_NE(roomy.DepthLine().find("one process"), std::string::npos);

  const double budget = 0.5 * (FusionMemoryGb(scene, kMaxTiles) + fusion);
  const MemoryPlan tight = PlanMemory(scene, {std::min(budget, 0.99 * depth), "test"});
  EXPECT_TRUE(tight.depth_chunked());
  EXPECT_TRUE(tight.fusion_tiled());
  EXPECT_FALSE(tight.depth_over);
  EXPECT_FALSE(tight.fusion_over);
  EXPECT_LE(tight.chunk_gb, tight.budget_gb);
  EXPECT_LE(tight.tile_gb, tight.budget_gb);
  EXPECT_GE(tight.num_chunks * tight.chunk_size, 1000);
  // The fewest tiles that fit.
  EXPECT_GT(FusionMemoryGb(scene, tight.num_tiles - 1), tight.budget_gb);
  EXPECT_NE(tight.FusionLine().find(std::to_string(tight.num_tiles) + " tiles"), std::string::npos);

  const MemoryPlan tiny = PlanMemory(scene, {0.001, "test"});
  EXPECT_TRUE(tiny.depth_chunked() && tiny.depth_over);
  EXPECT_TRUE(tiny.fusion_tiled() && tiny.fusion_over);
  EXPECT_NE(tiny.DepthLine().find("still over the budget"), std::string::npos);
}

}  // namespace
}  // namespace pipeline
}  // namespace mvs2
