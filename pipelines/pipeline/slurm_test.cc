// mvs2-pipeline --executor slurm on a real one-node Slurm cluster (tests/slurm_cluster.h): the cloud equals the
// local executor's, a chunk killed mid-run is retried, a chunk that fails twice is named with its log, and a
// rerun resumes. The rendered 6-view scene with its exact model (--sparse) and the shipped weights.
#include <signal.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/file_io.h"
#include "pipelines/pipeline/testing.h"
#include "tests/slurm_cluster.h"
#include "tests/test_util.h"

namespace fs = std::filesystem;

namespace mvs2 {
namespace {

std::string Quote(const std::string& s) { return "'" + s + "'"; }

class SlurmTest : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!cluster_.Start()) {
      if (test::SlurmCluster::Required()) FAIL() << cluster_.why();
      GTEST_SKIP() << cluster_.why();
    }
    pipeline::testing::WriteSmallScene(dir_ / "scene");
  }

  // mvs2-pipeline on the scene into OUT, 2 agreeing views, chunks of 2 references and 2 fusion tiles.
  test::CommandResult Pipeline(const std::string& out, const std::string& extra) {
    return test::RunCommand(Quote(test::BuildPath("pipelines/mvs2-pipeline")) + " " + Quote(dir_ / "scene/images") +
                            " " + Quote(out) + " --sparse " + Quote(dir_ / "scene/sparse") +
                            " --min_num_pixels 2 --threads 1 " + extra + " 2>&1");
  }
  test::CommandResult OnSlurm(const std::string& out, const std::string& extra = "") {
    return Pipeline(out, "--executor slurm --slurm_chunk_size 2 --slurm_num_tiles 2 --slurm_poll_seconds 0.5 " + extra);
  }

  // Waits for OUT's task PHASE-INDEX to run attempt `attempt`, then kills that attempt's process (SIGKILL).
  static void KillAttempt(const std::string& out, const std::string& task, int attempt) {
    const std::string status = out + "/.mvs2/slurm/status/" + task;
    const std::string running = "running attempt=" + std::to_string(attempt) + " pid=";
    const auto start = std::chrono::steady_clock::now();
    while (std::chrono::steady_clock::now() - start < std::chrono::minutes(5)) {
      std::ifstream in(status);
      std::string line;
      std::getline(in, line);
      if (line.rfind(running, 0) == 0) {
        const pid_t pid = static_cast<pid_t>(std::atol(line.c_str() + running.size()));
        ASSERT_GT(pid, 0) << line;
        ASSERT_EQ(::kill(pid, SIGKILL), 0) << "pid " << pid << " of " << line;
        return;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    FAIL() << task << " never ran attempt " << attempt << " (" << status << ")";
  }

  test::TempDir dir_;
  test::SlurmCluster cluster_;  // stopped before dir_ goes
};

TEST_F(SlurmTest, TheCloudIsTheLocalOneAndAKilledChunkIsRetried) {
  const test::CommandResult local = Pipeline(dir_ / "local", "");
  ASSERT_EQ(local.exit_code, 0) << local.output;
  const std::string out = dir_ / "slurm";
  const test::CommandResult submitted = OnSlurm(out, "--detach");
  ASSERT_EQ(submitted.exit_code, 0) << submitted.output;
  EXPECT_THAT(submitted.output, ::testing::HasSubstr("submitted depth_photometric as Slurm job"));
  EXPECT_THAT(submitted.output, ::testing::HasSubstr("Submitted (--detach)"));
  KillAttempt(out, "depth_photometric-1", 1);

  const test::CommandResult followed = OnSlurm(out);
  ASSERT_EQ(followed.exit_code, 0) << followed.output;
  EXPECT_THAT(followed.output, ::testing::HasSubstr("still queued or running"));
  EXPECT_THAT(followed.output, ::testing::HasSubstr("retried once: depth_photometric chunk 1")) << followed.output;
  EXPECT_THAT(followed.output, ::testing::HasSubstr("fusion_tile: job "));
  EXPECT_THAT(ReadFile(out + "/.mvs2/slurm/status/depth_photometric-1"), ::testing::StartsWith("ok attempt=2"));
  EXPECT_TRUE(fs::exists(out + "/.mvs2/slurm/logs/depth_photometric-1.attempt2.log"));
  for (int tile = 1; tile <= 2; ++tile) EXPECT_TRUE(fs::exists(out + "/fusion_tiles/tile-" + std::to_string(tile) + "-of-2.ply"));

  const std::string fused = ReadFile(dir_ / "local/fused.ply");
  EXPECT_GT(fused.size(), 2000u) << "the local cloud is (nearly) empty: nothing to compare";
  EXPECT_TRUE(ReadFile(out + "/fused.ply") == fused) << "the Slurm cloud differs from the local one";
  EXPECT_TRUE(ReadFile(out + "/fused.ply.vis") == ReadFile(dir_ / "local/fused.ply.vis"));
  EXPECT_TRUE(fs::exists(out + "/report.html"));

  // A rerun submits nothing: it reports.
  const test::CommandResult again = OnSlurm(out);
  ASSERT_EQ(again.exit_code, 0) << again.output;
  EXPECT_THAT(again.output, ::testing::HasSubstr("finished before"));
  EXPECT_THAT(again.output, ::testing::Not(::testing::HasSubstr("submitted")));
}

TEST_F(SlurmTest, AChunkThatFailsTwiceIsNamedWithItsLogAndARerunResumes) {
  const std::string out = dir_ / "slurm";
  const test::CommandResult submitted = OnSlurm(out, "--detach");
  ASSERT_EQ(submitted.exit_code, 0) << submitted.output;
  KillAttempt(out, "depth_geometric-0", 1);
  KillAttempt(out, "depth_geometric-0", 2);
  const test::CommandResult failed = OnSlurm(out);
  EXPECT_NE(failed.exit_code, 0) << failed.output;
  const std::string log = out + "/.mvs2/slurm/logs/depth_geometric-0.attempt2.log";
  EXPECT_THAT(failed.output, ::testing::HasSubstr("depth_geometric chunk 0 failed twice (exit 137), log: " + log))
      << failed.output;
  EXPECT_THAT(failed.output, ::testing::HasSubstr("error: mvs2-pipeline: "));
  EXPECT_THAT(failed.output, ::testing::HasSubstr("1 Slurm task(s) did not finish after a retry: depth_geometric chunk 0"));
  EXPECT_FALSE(fs::exists(out + "/fused.ply"));
  // The later phases were cancelled, not left waiting on a dependency that can never be met.
  std::string queued = test::RunCommand("squeue -h -o %i").output;
  for (int i = 0; i < 150 && !queued.empty(); ++i) {  // cancelled jobs pass through COMPLETING
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
    queued = test::RunCommand("squeue -h -o %i").output;
  }
  EXPECT_EQ(queued, "");

  const test::CommandResult resumed = OnSlurm(out);
  ASSERT_EQ(resumed.exit_code, 0) << resumed.output;
  EXPECT_THAT(resumed.output, ::testing::HasSubstr("submitted sfm as Slurm job"));
  EXPECT_TRUE(fs::exists(out + "/fused.ply")) << resumed.output;
  // The chunks that had finished kept their maps: their second runs resumed them.
  EXPECT_THAT(ReadFile(out + "/.mvs2/slurm/logs/depth_photometric-0.attempt1.log"),
              ::testing::HasSubstr("already have all their maps"));
}

}  // namespace
}  // namespace mvs2
