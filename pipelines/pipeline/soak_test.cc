// mvs2-pipeline under hostile conditions, run as the real binary on the tiny synthetic scene of pipeline_test:
// `kill -9` at seeded random moments of every stage, one run after the other in one OUT; a filesystem that
// fills up during the depth stage; a read-only OUT and a read-only OUT/.mvs2. After each, nothing half-written
// that a reader trusts, nothing finished recomputed, and a rerun with room again gives the uninterrupted result.
#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/mount.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <iostream>
#include <map>
#include <optional>
#include <regex>
#include <set>
#include <sstream>
#include <thread>

#include <gtest/gtest.h>

#include "colmap_plugin/dense_io.h"
#include "colmap_plugin/ply_io.h"
#include "colmap_plugin/sparse_model.h"
#include "core/file_io.h"
#include "pipelines/pipeline/stage_record.h"
#include "pipelines/pipeline/testing.h"
#include "tests/test_util.h"

extern char** environ;

namespace fs = std::filesystem;

namespace mvs2 {
namespace {

using Clock = std::chrono::steady_clock;

double SecondsSince(Clock::time_point start) { return std::chrono::duration<double>(Clock::now() - start).count(); }

// The stages of a --sparse --mesh run, in order, and "startup" (the process before its first stage line).
const std::vector<std::string> kStages = {"check", "undistort", "align", "depth", "fusion", "mesh", "report"};
constexpr int kViews = 6;

// A tmpfs (or a read-only bind) mounted for one test, unmounted when the object dies, before the TempDir that
// holds it. Needs root (CAP_SYS_ADMIN).
class Mount {
 public:
  // Mounts a tmpfs of `size` ("2m") on `dir`; false (with why()) when this process may not.
  bool Tmpfs(const std::string& dir, const std::string& size) {
    fs::create_directories(dir);
    if (::mount("tmpfs", dir.c_str(), "tmpfs", 0, ("size=" + size).c_str()) != 0) return Fail(dir);
    dirs_.push_back(dir);
    return true;
  }
  bool Remount(const std::string& dir, const std::string& size, bool read_only) {
    const unsigned long flags = MS_REMOUNT | (read_only ? MS_RDONLY : 0);
    return ::mount("tmpfs", dir.c_str(), "tmpfs", flags, ("size=" + size).c_str()) == 0 || Fail(dir);
  }
  // `dir` read-only in place (a bind mount of itself), whatever its filesystem.
  bool ReadOnlyBind(const std::string& dir) {
    if (::mount(dir.c_str(), dir.c_str(), nullptr, MS_BIND, nullptr) != 0) return Fail(dir);
    dirs_.push_back(dir);
    return ::mount(nullptr, dir.c_str(), nullptr, MS_REMOUNT | MS_BIND | MS_RDONLY, nullptr) == 0 || Fail(dir);
  }
  ~Mount() {
    for (auto it = dirs_.rbegin(); it != dirs_.rend(); ++it) {
      if (::umount(it->c_str()) != 0) ::umount2(it->c_str(), MNT_DETACH);
    }
  }
  const std::string& why() const { return why_; }

 private:
  bool Fail(const std::string& dir) {
    why_ = "cannot mount on " + dir + ": " + std::strerror(errno) +
           (::geteuid() == 0 ? "" : " (not root)") + "; this test needs root and CAP_SYS_ADMIN (scripts/test.sh runs so)";
    return false;
  }
  std::vector<std::string> dirs_;
  std::string why_;
};

// Where a test that needs mounts cannot have them: skipped, or failed where the environment says it must run.
#define MOUNT_OR_SKIP(call, mount)                                                        \
  do {                                                                                    \
    if (!(call)) {                                                                        \
      if (std::getenv("MVS2_REQUIRE_MOUNTS") != nullptr) FAIL() << (mount).why();         \
      GTEST_SKIP() << (mount).why();                                                      \
    }                                                                                     \
  } while (0)

std::string Quote(const std::string& s) { return "'" + s + "'"; }

std::vector<std::string> Lines(const std::string& text) {
  std::vector<std::string> lines;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) lines.push_back(line);
  return lines;
}

// Every file under `dir` (hidden ones too) with its size and modification time: what "nothing written" compares.
std::map<std::string, std::pair<uintmax_t, fs::file_time_type>> Snapshot(const std::string& dir) {
  std::map<std::string, std::pair<uintmax_t, fs::file_time_type>> files;
  if (!fs::exists(dir)) return files;
  for (const auto& entry : fs::recursive_directory_iterator(dir)) {
    const std::string name = fs::relative(entry.path(), dir).string();
    files[name] = {entry.is_regular_file() ? entry.file_size() : 0, entry.last_write_time()};
  }
  return files;
}

std::vector<std::string> TemporaryFiles(const std::string& dir) {
  std::vector<std::string> found;
  for (const auto& entry : fs::recursive_directory_iterator(dir)) {
    if (entry.path().filename().string().find(".tmp-") != std::string::npos) found.push_back(entry.path().string());
  }
  return found;
}

// A process started with its output in a log file, watched from here: the moments its stage lines appear,
// and a kill -9 at a chosen moment.
struct KillPlan {
  std::string stage;     // "" = never; "startup" = counted from the spawn; else from the stage's first line
  double offset = 0.0;   // seconds after that, or when the stage's "done" line appears if that comes first
};
struct WatchedRun {
  int exit_code = -1;  // 128 + 9 when killed
  std::string log;
  double seconds = 0.0;
  std::map<std::string, double> started, finished;  // stage -> seconds after the spawn its lines appeared
};

const std::regex& StageLine() {
  static const std::regex line(R"(^\[\d+/\d+\] ([a-z]+): (.*)$)");
  return line;
}

WatchedRun RunWatched(const std::vector<std::string>& args, const std::string& log_path, const KillPlan& plan) {
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, STDOUT_FILENO, log_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_adddup2(&actions, STDOUT_FILENO, STDERR_FILENO);
  posix_spawn_file_actions_addopen(&actions, STDIN_FILENO, "/dev/null", O_RDONLY, 0);
  std::vector<std::string> strings = args;
  std::vector<char*> argv;
  for (std::string& s : strings) argv.push_back(s.data());
  argv.push_back(nullptr);
  const Clock::time_point start = Clock::now();
  pid_t pid = 0;
  const int spawn_error = ::posix_spawn(&pid, argv[0], &actions, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  WatchedRun run;
  if (spawn_error != 0) {
    ADD_FAILURE() << "cannot start " << args[0] << ": " << std::strerror(spawn_error);
    return run;
  }
  std::optional<double> kill_at;
  if (plan.stage == "startup") kill_at = plan.offset;
  size_t parsed = 0;  // bytes of the log already split into lines
  std::string text;
  auto read_log = [&]() {
    text = ReadFile(log_path);
    const double now = SecondsSince(start);
    while (true) {
      const size_t end = text.find('\n', parsed);
      if (end == std::string::npos) break;
      const std::string line = text.substr(parsed, end - parsed);
      parsed = end + 1;
      std::smatch m;
      if (!std::regex_match(line, m, StageLine())) continue;
      const std::string stage = m[1];
      if (!run.started.count(stage)) run.started[stage] = now;
      if (m[2].str().rfind("done ", 0) == 0) run.finished[stage] = now;
      if (stage != plan.stage) continue;
      if (!kill_at) kill_at = now + plan.offset;
      // A stage that ends sooner than in the measured run (the depth stage resuming views, or one skipped) is
      // killed at its end rather than somewhere later, so that every later stage keeps its kills.
      if (m[2].str().rfind("done ", 0) == 0) kill_at = std::min(*kill_at, now);
    }
  };
  int status = 0;
  while (true) {
    const pid_t done = ::waitpid(pid, &status, WNOHANG);
    if (done == pid) break;
    read_log();
    if (kill_at && SecondsSince(start) >= *kill_at) {
      ::kill(pid, SIGKILL);
      while (::waitpid(pid, &status, 0) < 0 && errno == EINTR) {
      }
      break;
    }
    std::this_thread::sleep_for(std::chrono::microseconds(300));
  }
  run.seconds = SecondsSince(start);
  read_log();
  run.log = text;
  run.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  return run;
}

class SoakTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new test::TempDir();
    pipeline::testing::WriteSmallScene(*dir_ / "scene");  // pipeline_test's scene (kViews views)
    pipeline::testing::WriteTinyCheckpoint(*dir_ / "tiny.ckpt");
  }
  static void TearDownTestSuite() { delete dir_; }

  static std::string Scene(const std::string& sub) { return *dir_ / ("scene/" + sub); }

  // mvs2-pipeline IMAGES OUT from the scene's exact model, 2 threads (deterministic), D = 16, and `extra`.
  static std::vector<std::string> Args(const std::string& out, const std::vector<std::string>& extra) {
    std::vector<std::string> args = {test::BuildPath("pipelines/mvs2-pipeline"), Scene("images"), out, "--sparse",
                                     Scene("sparse"), "--num_depths", "16", "--threads", "2"};
    args.insert(args.end(), extra.begin(), extra.end());
    return args;
  }
  static test::CommandResult Run(const std::vector<std::string>& args) {
    std::string command;
    for (const std::string& arg : args) command += Quote(arg) + " ";
    return test::RunCommand(command);
  }
  static std::vector<std::string> Tiny(std::vector<std::string> extra = {}) {
    extra.insert(extra.begin(), {"--weights", *dir_ / "tiny.ckpt"});
    return extra;
  }

  // A failed run: non-zero exit and exactly one error line, the last one, containing each of `what`.
  static void ExpectOneLineError(const test::CommandResult& result, const std::vector<std::string>& what) {
    EXPECT_NE(result.exit_code, 0) << result.output;
    const std::vector<std::string> lines = Lines(result.output);
    ASSERT_FALSE(lines.empty());
    const std::string& last = lines.back();
    EXPECT_EQ(last.rfind("error: mvs2-pipeline: ", 0), 0u) << result.output;
    for (const std::string& w : what) EXPECT_NE(last.find(w), std::string::npos) << "expected '" << w << "' in: " << last;
    EXPECT_EQ(std::count_if(lines.begin(), lines.end(),
                            [](const std::string& l) { return l.find("error") != std::string::npos; }),
              1)
        << result.output;
  }

  static test::TempDir* dir_;
};
test::TempDir* SoakTest::dir_ = nullptr;

// What a reader of OUT may trust, checked on a copy (the readers finish an interrupted file-set commit, which
// must not change what the next run starts from): every stage record is complete and they form a prefix of the
// stages; every fused.ply loads with its .vis; every map file (temporaries aside) loads; a finished
// undistortion's model and images load; a mesh and a report are whole.
void ExpectNothingHalfWritten(const std::string& out, const std::string& scratch, const std::string& when) {
  SCOPED_TRACE(when);
  RemoveAll(scratch);
  if (!fs::exists(out)) return;  // killed before it made OUT
  fs::copy(out, scratch, fs::copy_options::recursive);
  bool gap = false;
  for (const std::string& stage : kStages) {
    const std::string path = pipeline::RecordPath(scratch, stage);
    if (!fs::exists(path)) {
      gap = true;
      continue;
    }
    EXPECT_FALSE(gap) << stage << ".done exists but an earlier stage's record does not";
    EXPECT_TRUE(pipeline::ReadRecord(path).has_value()) << path << " is incomplete:\n" << ReadFile(path);
  }
  if (fs::exists(scratch + "/.mvs2/depth.started")) {
    EXPECT_TRUE(pipeline::ReadRecord(scratch + "/.mvs2/depth.started").has_value());
  }
  if (fs::exists(scratch + "/fused.ply")) {
    try {
      const std::vector<FusedPoint> points = colmap::ReadFusedPly(scratch + "/fused.ply");
      EXPECT_TRUE(fs::exists(scratch + "/fused.ply.vis"));
      for (const FusedPoint& p : points) ASSERT_FALSE(p.visibility.empty()) << "fused.ply.vis does not match";
    } catch (const std::exception& e) {
      ADD_FAILURE() << e.what();
    }
  }
  for (const char* dir : {"depth_maps", "normal_maps", "confidence_maps", "occlusion_maps"}) {
    const fs::path maps = fs::path(scratch) / "stereo" / dir;
    if (!fs::is_directory(maps)) continue;
    for (const auto& entry : fs::directory_iterator(maps)) {
      const std::string name = entry.path().filename().string();
      if (name[0] == '.') continue;  // a temporary of the killed writer: no reader looks at it
      try {
        if (std::string(dir) == "normal_maps") colmap::ReadNormalMap(entry.path().string());
        else colmap::ReadDepthMap(entry.path().string());
      } catch (const std::exception& e) {
        ADD_FAILURE() << e.what();
      }
    }
  }
  try {
    if (fs::exists(pipeline::RecordPath(scratch, "undistort"))) {
      colmap::ReadSparseModel(scratch + "/sparse");
      for (const std::string& image : colmap::ListImages(scratch + "/images")) colmap::ReadImage(scratch + "/images/" + image);
    }
    if (fs::exists(scratch + "/meshed-poisson.ply")) colmap::ReadPlyMesh(scratch + "/meshed-poisson.ply");
  } catch (const std::exception& e) {
    ADD_FAILURE() << e.what();
  }
  if (fs::exists(pipeline::RecordPath(scratch, "report"))) {
    const std::string report = ReadFile(scratch + "/report.html");
    EXPECT_NE(report.find("</body></html>"), std::string::npos) << "report.html is cut short";
  }
}

// No process of the killed run (a colmap step it started) still works in OUT: it would race the rerun.
void ExpectNoProcessLeftIn(const std::string& out) {
  std::vector<std::string> left;
  // 100 ms for the kernel to deliver the colmap step's death signal: far less than a step runs, so one that
  // merely finishes on its own is caught.
  for (int attempt = 0; attempt < 10; ++attempt) {
    left.clear();
    for (const auto& entry : fs::directory_iterator("/proc")) {
      const std::string pid = entry.path().filename().string();
      if (pid.find_first_not_of("0123456789") != std::string::npos) continue;
      std::string cmdline;
      try {
        cmdline = ReadFile(entry.path().string() + "/cmdline");
      } catch (const std::exception&) {
        continue;  // gone
      }
      std::replace(cmdline.begin(), cmdline.end(), '\0', ' ');
      if (cmdline.find(out + "/") != std::string::npos || cmdline.find(out + " ") != std::string::npos) {
        left.push_back(pid + ": " + cmdline);
      }
    }
    if (left.empty()) return;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ADD_FAILURE() << "still running in " << out << " after the pipeline was killed:\n" << left.front();
}

// What OUT holds when a run starts: the stages with records, and the views whose maps a rerun must keep
// (patch_match_stereo.cc: a view is done when its record's key of that pass is set and the pass's maps exist).
struct StartState {
  std::set<std::string> done;
  int raw_complete = 0, complete = 0;
};

StartState ReadStartState(const std::string& out) {
  StartState state;
  for (const std::string& stage : kStages) {
    if (pipeline::ReadRecord(pipeline::RecordPath(out, stage))) state.done.insert(stage);
  }
  const std::string records = out + "/stereo/mvs2_records";
  if (!fs::is_directory(records)) return state;
  auto exist = [&](const std::vector<std::string>& paths) {
    return std::all_of(paths.begin(), paths.end(), [](const std::string& p) { return fs::is_regular_file(p); });
  };
  for (const auto& entry : fs::directory_iterator(records)) {
    const std::string file = entry.path().filename().string();
    if (file[0] == '.' || entry.path().extension() != ".txt") continue;
    const std::string name = file.substr(0, file.size() - 4);
    std::string raw, geometric;
    for (const std::string& line : Lines(ReadFile(entry.path().string()))) {
      if (line.rfind("raw=", 0) == 0) raw = line.substr(4);
      if (line.rfind("geometric=", 0) == 0) geometric = line.substr(10);
    }
    const bool raw_done = !raw.empty() && exist({colmap::MapPath(out, name, colmap::MapKind::kDepth, "photometric"),
                                                 colmap::MapPath(out, name, colmap::MapKind::kNormal, "photometric"),
                                                 out + "/stereo/confidence_maps/" + name + ".bin"});
    const bool geometric_done =
        raw_done && !geometric.empty() &&
        exist({colmap::MapPath(out, name, colmap::MapKind::kDepth, "geometric"),
               colmap::MapPath(out, name, colmap::MapKind::kNormal, "geometric"),
               out + "/stereo/occlusion_maps/" + name + ".bin"});
    state.raw_complete += raw_done;
    state.complete += geometric_done;
  }
  return state;
}

// The run's log against what it started from: a stage recorded before is "done before, skipped" once the run
// gets there (and never runs); the depth stage, when it runs, resumes exactly the views that were complete and
// predicts only the others. `finished`: the run was not killed, so it got everywhere.
void ExpectNothingRecomputed(const WatchedRun& run, const StartState& start, bool finished, const std::string& when) {
  SCOPED_TRACE(when);
  std::map<std::string, std::string> first_line;  // stage -> what its first stage line said
  int resumed = -1, raw_total = -1, geometric_total = -1;
  bool past_resume_point = false;
  const std::regex resumed_line(R"(^patch_match_stereo: (\d+) of (\d+) images already have all their maps)");
  const std::regex raw_progress(R"(^\[\d+/(\d+)\] depth \S+ \()");
  const std::regex geometric_progress(R"(^\[\d+/(\d+)\] geometric filter )");
  for (const std::string& line : Lines(run.log)) {
    std::smatch m;
    if (std::regex_match(line, m, StageLine())) {
      if (!first_line.count(m[1])) first_line[m[1]] = m[2];
      if (m[1] == "depth" && m[2].str().rfind("done in", 0) == 0) past_resume_point = true;
    } else if (std::regex_search(line, m, resumed_line)) {
      resumed = std::stoi(m[1]);
      EXPECT_EQ(std::stoi(m[2]), kViews);
    } else if (std::regex_search(line, m, raw_progress)) {
      if (raw_total < 0) raw_total = std::stoi(m[1]);
      past_resume_point = true;
    } else if (std::regex_search(line, m, geometric_progress)) {
      if (geometric_total < 0) geometric_total = std::stoi(m[1]);
      past_resume_point = true;
    }
    EXPECT_EQ(line.find("made from other inputs or options"), std::string::npos) << line;
  }
  for (const std::string& stage : kStages) {
    if (!start.done.count(stage)) continue;
    if (!first_line.count(stage)) {
      EXPECT_FALSE(finished) << stage << ": no line in the log of a finished run\n" << run.log;
      continue;
    }
    EXPECT_EQ(first_line[stage].rfind("done before, skipped", 0), 0u)
        << stage << " was recorded as done but ran again: " << first_line[stage] << "\n" << run.log;
  }
  if (start.done.count("depth")) return;
  if (resumed >= 0 || past_resume_point) {
    EXPECT_EQ(std::max(resumed, 0), start.complete) << "views resumed\n" << run.log;
  }
  if (raw_total >= 0) {
    EXPECT_EQ(raw_total, kViews - start.raw_complete) << "views predicted\n" << run.log;
  }
  if (geometric_total >= 0) {
    EXPECT_EQ(geometric_total, kViews - start.complete) << "views filtered\n" << run.log;
  }
  if (finished) {
    EXPECT_TRUE(past_resume_point) << run.log;
    // Every view whose first pass was complete skips it, so a finished run predicts none or the rest.
    if (start.raw_complete == kViews) {
      EXPECT_EQ(raw_total, -1) << run.log;
    }
  }
}

// Twenty kill -9 of one OUT, one run after the other, at seeded moments of every stage (startup included) as an
// uninterrupted run measured first spends them, then a run to the end: the uninterrupted cloud, byte for byte.
TEST_F(SoakTest, TwentyKillsAtRandomMomentsOfEveryStage) {
  test::TempDir tmp;
  // The shipped weights: the tiny untrained network fuses too few points for colmap poisson_mesher (it crashes
  // on 3), and --mesh belongs in the soak.
  const std::vector<std::string> extra = {"--min_num_pixels", "2", "--mesh"};
  // A killed poisson_mesher leaves its PR_XXXXXX temporaries in its working folder: that must be inside OUT.
  auto poisson_leftovers = [] {
    int count = 0;
    for (const auto& entry : fs::directory_iterator(fs::current_path())) {
      count += entry.path().filename().string().rfind("PR_", 0) == 0;
    }
    return count;
  };
  const int leftovers_before = poisson_leftovers();
  const WatchedRun reference = RunWatched(Args(tmp / "reference", extra), tmp / "reference.log", {});
  ASSERT_EQ(reference.exit_code, 0) << reference.log;
  for (const std::string& stage : kStages) {
    ASSERT_TRUE(reference.started.count(stage) && reference.finished.count(stage)) << stage << "\n" << reference.log;
  }
  // Each stage's window in the uninterrupted run: from its first line (the spawn, for startup) to its last.
  std::vector<std::string> windows = {"startup"};
  windows.insert(windows.end(), kStages.begin(), kStages.end());
  std::map<std::string, double> begin, length;
  begin["startup"] = 0;
  length["startup"] = reference.started.at("check");
  for (const std::string& stage : kStages) {
    begin[stage] = reference.started.at(stage);
    length[stage] = reference.finished.at(stage) - reference.started.at(stage);
  }
  // Two moments in each window, four more anywhere in the run (so the long stages get more), in stage order so
  // that each run starts where the last was killed.
  std::vector<std::pair<int, double>> moments;  // window index, offset into it
  for (size_t w = 0; w < windows.size(); ++w) {
    for (int k = 0; k < 2; ++k) moments.push_back({static_cast<int>(w), test::Uniform(0, 1) * length[windows[w]]});
  }
  while (moments.size() < 20) {
    const double t = test::Uniform(0, reference.finished.at("report"));
    int w = static_cast<int>(windows.size()) - 1;
    while (w > 0 && begin[windows[w]] > t) --w;
    moments.push_back({w, t - begin[windows[w]]});
  }
  std::sort(moments.begin(), moments.end());

  const std::string out = tmp / "out";
  std::map<std::string, int> landed;  // the stage each kill interrupted
  int killed = 0;
  const Clock::time_point soak_start = Clock::now();
  for (size_t k = 0; k <= moments.size(); ++k) {
    const bool last = k == moments.size();
    KillPlan plan;
    if (!last) plan = {windows[moments[k].first], moments[k].second};
    const std::string when = last ? "the final run" : "run " + std::to_string(k + 1) + ", killed " +
                                                          std::to_string(plan.offset) + " s into " + plan.stage;
    const StartState start = ReadStartState(out);
    const WatchedRun run = RunWatched(Args(out, extra), tmp / ("run" + std::to_string(k) + ".log"), plan);
    if (last) {
      ASSERT_EQ(run.exit_code, 0) << run.log;
    } else if (run.exit_code == 128 + SIGKILL) {
      ++killed;
      // Where it was: before its first stage line, or in the first stage without a record.
      std::string stage = "startup";
      if (run.started.count("check")) {
        stage = "(after report)";
        for (const std::string& s : kStages) {
          if (!fs::exists(pipeline::RecordPath(out, s))) {
            stage = s;
            break;
          }
        }
      }
      ++landed[stage];
      ExpectNoProcessLeftIn(out);
    } else {
      ASSERT_EQ(run.exit_code, 0) << when << "\n" << run.log;
      ++landed["(finished first)"];
    }
    ExpectNothingRecomputed(run, start, run.exit_code == 0, when);
    ExpectNothingHalfWritten(out, tmp / "scratch", when);
    if (HasFatalFailure()) return;
  }
  const double soak_seconds = SecondsSince(soak_start);
  EXPECT_EQ(ReadFile(out + "/fused.ply"), ReadFile(tmp / "reference/fused.ply"));
  EXPECT_EQ(ReadFile(out + "/fused.ply.vis"), ReadFile(tmp / "reference/fused.ply.vis"));
  // The mesh's header names its paths and poisson_mesher's timings: the same vertices, colours and triangles.
  // Vertices bit for bit: colmap's poisson_mesher writes some as NaN, which no value equals.
  const colmap::PlyMesh mesh = colmap::ReadPlyMesh(out + "/meshed-poisson.ply");
  const colmap::PlyMesh reference_mesh = colmap::ReadPlyMesh(tmp / "reference/meshed-poisson.ply");
  ASSERT_EQ(mesh.vertices.size(), reference_mesh.vertices.size());
  EXPECT_EQ(std::memcmp(mesh.vertices.data(), reference_mesh.vertices.data(),
                        mesh.vertices.size() * sizeof(Eigen::Vector3f)),
            0);
  EXPECT_EQ(mesh.colors, reference_mesh.colors);
  EXPECT_EQ(mesh.triangles, reference_mesh.triangles);
  EXPECT_TRUE(TemporaryFiles(out).empty());
  std::ostringstream table;
  for (const std::string& w : windows) table << " " << w << " " << landed[w] << " (" << length[w] << " s)";
  for (const auto& [stage, count] : landed) {
    if (std::find(windows.begin(), windows.end(), stage) == windows.end()) table << " " << stage << " " << count;
  }
  std::cout << "soak: uninterrupted run " << reference.seconds << " s; " << killed << " kills in " << soak_seconds
            << " s, by stage:" << table.str() << std::endl;
  RecordProperty("kills_by_stage", table.str());
  EXPECT_GE(killed, 15) << "most planned kills must land before the run ends";
  EXPECT_EQ(poisson_leftovers(), leftovers_before) << "a killed colmap poisson_mesher wrote outside OUT";
}


// A filesystem that fills up in the depth stage (2 MB: the undistorted images fit, the maps do not), with the
// free-space check off: one line naming the file and the reason, nothing half-written, no record of the stage;
// with room again the rerun finishes with the uninterrupted result. The check itself stops it earlier.
TEST_F(SoakTest, AFullDiskStopsWithOneLineAndARerunWithRoomFinishes) {
  test::TempDir tmp;
  Mount mount;
  const std::string small = tmp / "small", out = small + "/out";
  MOUNT_OR_SKIP(mount.Tmpfs(small, "2m"), mount);
  const test::CommandResult reference = Run(Args(tmp / "reference", Tiny()));
  ASSERT_EQ(reference.exit_code, 0) << reference.output;

  const std::vector<std::string> args = Args(out, Tiny({"--min_free_space_gb", "0"}));
  const test::CommandResult full = Run(args);
  ExpectOneLineError(full, {out + "/stereo/", "No space left on device"});
  EXPECT_TRUE(fs::exists(pipeline::RecordPath(out, "undistort"))) << "the images were meant to fit";
  EXPECT_FALSE(fs::exists(pipeline::RecordPath(out, "depth")));
  EXPECT_EQ(TemporaryFiles(out), std::vector<std::string>());
  ExpectNothingHalfWritten(out, tmp / "scratch", "after the disk filled up");

  ASSERT_TRUE(mount.Remount(small, "64m", false)) << mount.why();
  const test::CommandResult rerun = Run(args);
  ASSERT_EQ(rerun.exit_code, 0) << rerun.output;
  EXPECT_NE(rerun.output.find("undistort: done before, skipped"), std::string::npos) << rerun.output;
  EXPECT_EQ(ReadFile(out + "/fused.ply"), ReadFile(tmp / "reference/fused.ply"));
  EXPECT_EQ(ReadFile(out + "/fused.ply.vis"), ReadFile(tmp / "reference/fused.ply.vis"));

  // Without --min_free_space_gb 0 the estimate stops it before the undistortion, in as many words.
  const std::string other = tmp / "other";
  MOUNT_OR_SKIP(mount.Tmpfs(other, "2m"), mount);
  const test::CommandResult checked = Run(Args(other + "/out", Tiny()));
  ExpectOneLineError(checked, {"no space left for the undistort stage: " + other + "/out has 0.00 GB free, it needs "
                               "about 0.10 GB; free some space or choose another output folder"});
  EXPECT_FALSE(fs::exists(pipeline::RecordPath(other + "/out", "undistort")));
}

// A read-only OUT (a read-only mount: root ignores permissions), new or holding a finished run, and a read-only
// OUT/.mvs2: one line naming the folder and the reason, and nothing written.
TEST_F(SoakTest, AReadOnlyOutputFolderStopsWithOneLineAndWritesNothing) {
  test::TempDir tmp;
  Mount mount;
  const std::string ro = tmp / "ro";
  MOUNT_OR_SKIP(mount.Tmpfs(ro, "256m"), mount);
  // A new OUT on a read-only filesystem.
  ASSERT_TRUE(mount.Remount(ro, "256m", true)) << mount.why();
  ExpectOneLineError(Run(Args(ro + "/new", Tiny())), {ro + "/new", "Read-only file system"});
  EXPECT_FALSE(fs::exists(ro + "/new"));

  // A finished OUT, then the filesystem read-only: the same run and one with another fusion option.
  ASSERT_TRUE(mount.Remount(ro, "256m", false)) << mount.why();
  const std::string out = ro + "/out";
  const test::CommandResult first = Run(Args(out, Tiny()));
  ASSERT_EQ(first.exit_code, 0) << first.output;
  ASSERT_TRUE(mount.Remount(ro, "256m", true)) << mount.why();
  const auto before = Snapshot(out);
  ExpectOneLineError(Run(Args(out, Tiny())), {out + "/.mvs2", "Read-only file system"});
  ExpectOneLineError(Run(Args(out, Tiny({"--min_num_pixels", "2"}))), {out + "/.mvs2", "Read-only file system"});
  EXPECT_TRUE(Snapshot(out) == before) << "files changed in a read-only OUT";

  // Only OUT/.mvs2 read-only (a read-only bind mount of itself), OUT writable.
  const std::string out2 = tmp / "out2";
  const test::CommandResult second = Run(Args(out2, Tiny()));
  ASSERT_EQ(second.exit_code, 0) << second.output;
  MOUNT_OR_SKIP(mount.ReadOnlyBind(out2 + "/.mvs2"), mount);
  const auto before2 = Snapshot(out2);
  ExpectOneLineError(Run(Args(out2, Tiny({"--min_num_pixels", "2"}))), {out2 + "/.mvs2", "Read-only file system"});
  EXPECT_TRUE(Snapshot(out2) == before2) << "files changed beside a read-only OUT/.mvs2";
}

}  // namespace
}  // namespace mvs2
