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

  // Waits for OUT's task PHASE-INDEX to run attempt `attempt` and returns its status line ("running attempt=N
  // pid=P host=H job=J ...").
  static std::string WaitForAttempt(const std::string& out, const std::string& task, int attempt) {
    const std::string status = out + "/.mvs2/slurm/status/" + task;
    const std::string running = "running attempt=" + std::to_string(attempt) + " pid=";
    const auto start = std::chrono::steady_clock::now();
    while (std::chrono::steady_clock::now() - start < std::chrono::minutes(5)) {
      std::ifstream in(status);
      std::string line;
      std::getline(in, line);
      if (line.rfind(running, 0) == 0) return line;
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    ADD_FAILURE() << task << " never ran attempt " << attempt << " (" << status << ")";
    return "";
  }

  // Kills attempt `attempt` of the task's command (SIGKILL): the job script sees it fail.
  static void KillAttempt(const std::string& out, const std::string& task, int attempt) {
    const std::string line = WaitForAttempt(out, task, attempt);
    const std::string running = "running attempt=" + std::to_string(attempt) + " pid=";
    ASSERT_FALSE(line.empty());
    const pid_t pid = static_cast<pid_t>(std::atol(line.c_str() + running.size()));
    ASSERT_GT(pid, 0) << line;
    ASSERT_EQ(::kill(pid, SIGKILL), 0) << "pid " << pid << " of " << line;
  }

  // Has Slurm end the job running attempt `attempt` of the task (scancel of its array element, by the job id the
  // script wrote), as a time limit, preemption or a lost node would: the script itself dies.
  static void CancelAttemptsJob(const std::string& out, const std::string& task, int attempt) {
    const std::string line = WaitForAttempt(out, task, attempt);
    ASSERT_FALSE(line.empty());
    const size_t at = line.find(" job=");
    ASSERT_NE(at, std::string::npos) << line;
    const std::string job = line.substr(at + 5, line.find(' ', at + 5) - at - 5);
    ASSERT_FALSE(job.empty()) << line;
    // The attempt's command is stopped first, so that it cannot finish (and its script write "ok") between the
    // status read above and the cancel: the cancel always ends a running task. Slurm's kill reaches a stopped
    // process too (SIGKILL, after SIGCONT and SIGTERM).
    const std::string running = "running attempt=" + std::to_string(attempt) + " pid=";
    const pid_t pid = static_cast<pid_t>(std::atol(line.c_str() + running.size()));
    ASSERT_GT(pid, 0) << line;
    ASSERT_EQ(::kill(pid, SIGSTOP), 0) << "pid " << pid << " of " << line << " ended before it could be cancelled";
    // scancel says "Invalid job id" on stderr but exits 0 for some ids: its output must be empty too.
    const test::CommandResult cancelled = test::RunCommand("scancel " + job + " 2>&1");
    ASSERT_EQ(cancelled.exit_code, 0) << cancelled.output;
    ASSERT_EQ(cancelled.output, "") << "scancel " << job;
  }

  // Waits until the cluster has no job left (cancelled jobs pass through COMPLETING); squeue's last answer.
  static std::string QueueWhenEmpty() {
    std::string queued = test::RunCommand("squeue -h -o %i").output;
    for (int i = 0; i < 150 && !queued.empty(); ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(200));
      queued = test::RunCommand("squeue -h -o %i").output;
    }
    return queued;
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

  // While the run follows, Slurm ends a geometric chunk's job: the follower submits that chunk again and the
  // later phases after it.
  test::CommandResult followed;
  std::thread follower([&]() { followed = OnSlurm(out); });
  CancelAttemptsJob(out, "depth_geometric-0", 1);
  follower.join();
  ASSERT_EQ(followed.exit_code, 0) << followed.output;
  EXPECT_THAT(followed.output, ::testing::HasSubstr("still queued or running"));
  EXPECT_THAT(followed.output, ::testing::HasSubstr("retried once: depth_photometric chunk 1")) << followed.output;
  EXPECT_THAT(followed.output, ::testing::HasSubstr("before depth_geometric chunk 0 finished: submitting it once more"));
  EXPECT_THAT(followed.output, ::testing::HasSubstr("resubmitted once: depth_geometric chunk 0 (Slurm ended job "));
  EXPECT_THAT(followed.output, ::testing::HasSubstr("CANCELLED"));
  EXPECT_THAT(followed.output, ::testing::HasSubstr("submitted fusion_tile again as Slurm job"));
  EXPECT_THAT(followed.output, ::testing::HasSubstr("fusion_tile: job "));
  EXPECT_THAT(ReadFile(out + "/.mvs2/slurm/status/depth_photometric-1"), ::testing::StartsWith("ok attempt=2"));
  EXPECT_THAT(ReadFile(out + "/.mvs2/slurm/status/depth_geometric-0"), ::testing::StartsWith("ok attempt=3"));
  EXPECT_TRUE(fs::exists(out + "/.mvs2/slurm/logs/depth_photometric-1.attempt2.log"));
  EXPECT_TRUE(fs::exists(out + "/.mvs2/slurm/logs/depth_geometric-0.attempt1.log"));
  EXPECT_TRUE(fs::exists(out + "/.mvs2/slurm/logs/depth_geometric-0.attempt3.log"));
  EXPECT_THAT(ReadFile(out + "/.mvs2/slurm/jobs"), ::testing::HasSubstr("retry.depth_geometric-0="));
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
  EXPECT_THAT(again.output, ::testing::Not(::testing::HasSubstr(" as Slurm job")));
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
  EXPECT_EQ(QueueWhenEmpty(), "");

  const test::CommandResult resumed = OnSlurm(out);
  ASSERT_EQ(resumed.exit_code, 0) << resumed.output;
  EXPECT_THAT(resumed.output, ::testing::HasSubstr("submitted sfm as Slurm job"));
  EXPECT_TRUE(fs::exists(out + "/fused.ply")) << resumed.output;
  // The chunks that had finished kept their maps: their second runs resumed them.
  EXPECT_THAT(ReadFile(out + "/.mvs2/slurm/logs/depth_photometric-0.attempt1.log"),
              ::testing::HasSubstr("already have all their maps"));
}

TEST_F(SlurmTest, AChunkWhoseJobSlurmEndsTwiceIsNamedWithItsLog) {
  const std::string out = dir_ / "slurm";
  const test::CommandResult submitted = OnSlurm(out, "--detach");
  ASSERT_EQ(submitted.exit_code, 0) << submitted.output;
  test::CommandResult followed;
  std::thread follower([&]() { followed = OnSlurm(out); });
  CancelAttemptsJob(out, "depth_photometric-0", 1);
  CancelAttemptsJob(out, "depth_photometric-0", 3);  // the resubmitted job's first attempt
  follower.join();
  EXPECT_NE(followed.exit_code, 0) << followed.output;
  EXPECT_THAT(followed.output, ::testing::HasSubstr("depth_photometric chunk 0 ended without finishing twice (Slurm "
                                                    "ended job "))
      << followed.output;
  EXPECT_THAT(followed.output, ::testing::HasSubstr(
                                   "), log: " + out + "/.mvs2/slurm/logs/depth_photometric-0.attempt3.log"));
  EXPECT_THAT(followed.output, ::testing::HasSubstr("1 Slurm task(s) did not finish after a retry: depth_photometric "
                                                    "chunk 0 ended without finishing twice"));
  EXPECT_THAT(followed.output, ::testing::HasSubstr("CANCELLED"));
  EXPECT_FALSE(fs::exists(out + "/fused.ply"));
  EXPECT_EQ(QueueWhenEmpty(), "");
}

}  // namespace
}  // namespace mvs2
