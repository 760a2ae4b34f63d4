// --executor slurm: the pipeline as jobs of a Slurm cluster that shares OUT (docs/PIPELINE.md, "Slurm").
//
// The submitting run prepares OUT (the photos' fingerprint, --overwrite), writes one batch script per phase into
// OUT/.mvs2/slurm/ and submits them with sbatch, each phase after the last (--dependency=afterok):
//   sfm                 one job: the check, sfm/undistort and align stages (mvs2-pipeline itself, its records)
//   depth_photometric   an array, one task per chunk of slurm_chunk_size references: photometric maps
//   depth_geometric     the same chunks again: geometric maps (they need the sources' photometric maps)
//   fusion_tile         an array, one task per tile: stereo_fusion --tile I/N
//   merge               one job: the depth stage (every map resumed) and the fusion stage (the tiles merged)
//   report              one job: mesh (with --mesh) and report
// Every task runs `mvs2-pipeline` again with the same arguments and --slurm_task PHASE --slurm_index I. The
// script runs a failed task a second time (attempt 2) before it gives up, and writes the task's state into
// OUT/.mvs2/slurm/status/PHASE-I ("running", "ok" or "failed", with the attempt, its log and times) by rename:
// the submitting run follows the jobs from these files and squeue, and a later run with the same OUT reads them
// to report, follow or resubmit.
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iomanip>
#include <map>
#include <sstream>
#include <thread>

#include "core/error.h"
#include "core/file_io.h"
#include "core/progress.h"
#include "core/strings.h"
#include "pipelines/pipeline/runner.h"

namespace fs = std::filesystem;

namespace mvs2 {
namespace pipeline {

namespace {

struct Phase {
  const char* name;
  const char* what;
  bool array;
};
constexpr Phase kPhases[] = {
    {"sfm", "structure from motion, undistortion, alignment", false},
    {"depth_photometric", "depth chunks, photometric maps", true},
    {"depth_geometric", "depth chunks, geometric maps", true},
    {"fusion_tile", "fusion tiles", true},
    {"merge", "depth check and merge of the tiles", false},
    {"report", "mesh and report", false},
};

std::string ShellQuote(const std::string& text) {
  std::string quoted = "'";
  for (const char c : text) {
    if (c == '\'') {
      quoted += "'\\''";
    } else {
      quoted += c;
    }
  }
  return quoted + "'";
}

// Runs a shell command line, stdout and stderr captured.
std::string Capture(const std::string& command, int* exit_code) {
  std::string output;
  FILE* pipe = ::popen((command + " 2>&1").c_str(), "r");
  MVS2_CHECK(pipe != nullptr, "cannot run '" << command << "'");
  char buffer[4096];
  size_t n = 0;
  while ((n = std::fread(buffer, 1, sizeof(buffer), pipe)) > 0) output.append(buffer, n);
  const int status = ::pclose(pipe);
  *exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + (WIFSIGNALED(status) ? WTERMSIG(status) : 0);
  return output;
}

bool OnPath(const std::string& program) {
  int code = 0;
  Capture("command -v " + ShellQuote(program), &code);
  return code == 0;
}

std::string SlurmDir(const std::string& out) { return (fs::absolute(out) / ".mvs2" / "slurm").string(); }

std::string StatusPath(const std::string& out, const std::string& phase, int index) {
  return (fs::path(SlurmDir(out)) / "status" / (phase + "-" + std::to_string(index))).string();
}

std::string ResultPath(const std::string& out, const std::string& phase, int index) {
  return (fs::path(SlurmDir(out)) / "results" / (phase + "-" + std::to_string(index) + ".txt")).string();
}

// OUT/.mvs2/slurm/status/PHASE-I: "STATE key=value ...", as the job script writes it.
struct TaskStatus {
  std::string state;  // "" (not started), "running", "ok", "failed"
  std::map<std::string, std::string> fields;
  std::string Field(const std::string& key) const {
    const auto it = fields.find(key);
    return it == fields.end() ? "" : it->second;
  }
};

TaskStatus ReadStatus(const std::string& path) {
  TaskStatus status;
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) return status;
  std::istringstream words(ReadFile(path));
  words >> status.state;
  std::string word;
  while (words >> word) {
    const size_t eq = word.find('=');
    if (eq != std::string::npos) status.fields[word.substr(0, eq)] = word.substr(eq + 1);
  }
  return status;
}

// Task `index` of a phase: chunks from 0, tiles from 1, single jobs 0.
int FirstIndex(const std::string& phase) { return phase == "fusion_tile" ? 1 : 0; }

std::string TaskName(const std::string& phase, int index) {
  if (phase == "fusion_tile") return "fusion tile " + std::to_string(index);
  if (phase.rfind("depth_", 0) == 0) return phase + " chunk " + std::to_string(index);
  return phase;
}

// The job ids of a submission, OUT/.mvs2/slurm/jobs: "PHASE=ID" lines, plus "chunks=C" and "tiles=T".
struct Submission {
  std::map<std::string, std::string> jobs;
  int chunks = 0, tiles = 0;
  bool empty() const { return jobs.empty(); }
};

Submission ReadSubmission(const std::string& out) {
  Submission submission;
  const std::string path = (fs::path(SlurmDir(out)) / "jobs").string();
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) return submission;
  for (const std::string& line : SplitString(ReadFile(path), '\n')) {
    const size_t eq = line.find('=');
    if (eq == std::string::npos) continue;
    const std::string key = line.substr(0, eq), value = line.substr(eq + 1);
    if (key == "chunks") {
      submission.chunks = std::atoi(value.c_str());
    } else if (key == "tiles") {
      submission.tiles = std::atoi(value.c_str());
    } else {
      submission.jobs[key] = value;
    }
  }
  return submission;
}

int NumTasks(const Submission& submission, const std::string& phase) {
  if (phase == "fusion_tile") return submission.tiles;
  if (phase.rfind("depth_", 0) == 0) return submission.chunks;
  return 1;
}

// The jobs of `ids` that Slurm still has queued or running (squeue; purged and finished jobs are not listed).
// With `held`, also "ID (REASON)" of those pending for a reason no scheduling ends: held by a user or an
// admin, or after a launch failure (a node's problem, "launch failed requeued held").
std::vector<std::string> AliveJobs(const std::vector<std::string>& ids, std::vector<std::string>* held = nullptr) {
  if (ids.empty()) return {};
  int code = 0;
  const std::string output = Capture("squeue -h -o '%F|%T|%r' -j " + JoinStrings(ids, ","), &code);
  std::vector<std::string> alive;
  if (code != 0) {
    // squeue fails when no id is known any more ("Invalid job id specified"); anything else is an error.
    MVS2_CHECK(output.find("Invalid job id") != std::string::npos,
               "squeue failed (exit " << code << "): " << FirstLine(output));
    return alive;
  }
  for (std::string line : SplitString(output, '\n')) {
    line.erase(line.find_last_not_of(" \t\r") + 1);
    const std::vector<std::string> fields = SplitString(line, '|');
    if (fields.empty() || fields[0].empty()) continue;
    if (std::find(alive.begin(), alive.end(), fields[0]) == alive.end()) alive.push_back(fields[0]);
    const std::string reason = fields.size() > 2 ? fields[2] : "";
    if (held != nullptr && (reason.find("held") != std::string::npos || reason.find("Held") != std::string::npos)) {
      held->push_back(fields[0] + " (" + reason + ")");
    }
  }
  return alive;
}

// Drops `--NAME VALUE` and `--NAME=VALUE` (or the switch `--NAME`) from arguments.
std::vector<std::string> WithoutOption(const std::vector<std::string>& arguments, const std::string& name,
                                       bool has_value) {
  std::vector<std::string> kept;
  for (size_t i = 0; i < arguments.size(); ++i) {
    if (arguments[i] == "--" + name) {
      if (has_value) ++i;
      continue;
    }
    if (arguments[i].rfind("--" + name + "=", 0) == 0) continue;
    kept.push_back(arguments[i]);
  }
  return kept;
}

}  // namespace

PipelineSummary Pipeline::RunOnSlurm(const std::string& fingerprint) {
  const PipelineOptions& o = options_;
  MVS2_CHECK(o.stop_after.empty(), "--stop_after is not supported with --executor slurm (the jobs run every stage)");
  for (const char* program : {"sbatch", "squeue", "scancel"}) {
    MVS2_CHECK(OnPath(program), "--executor slurm: " << program << " not found on PATH (Slurm's client commands)");
  }
  {
    // OUT as a local run prepares it (the photos' fingerprint, --overwrite), then the lock goes to the jobs.
    std::unique_ptr<FileLock> lock;
    PrepareOutput(fingerprint, &lock);
  }
  const std::string dir = SlurmDir(out_);
  for (const char* sub : {"status", "logs", "results"}) CreateDirectories((fs::path(dir) / sub).string());
  FileLock follow_lock((fs::path(dir) / "lock").string());
  MVS2_CHECK(follow_lock.TryLock(), out_ << ": another mvs2-pipeline is submitting or following this folder's Slurm "
                                            "jobs (" << follow_lock.path() << " is locked)");

  Submission submission = ReadSubmission(out_);
  std::vector<std::string> ids;
  for (const auto& [phase, id] : submission.jobs) ids.push_back(id);
  std::vector<std::string> alive = AliveJobs(ids);
  const auto finished_before = [&]() {
    if (ReadStatus(StatusPath(out_, "report", 0)).state != "ok") return false;
    std::vector<Stage> stages = BuildStages(fingerprint);
    return AllRecorded(stages);
  };
  if (!alive.empty()) {
    log() << "mvs2-pipeline: " << alive.size() << " Slurm job(s) of an earlier submission still queued or running ("
          << JoinStrings(alive, ", ") << "): following them" << std::endl;
  } else if (!submission.empty() && finished_before()) {
    log() << "mvs2-pipeline: the Slurm jobs of " << out_ << " finished before" << std::endl;
  } else {
    // Submit (again): the jobs skip what their records say is done, so a resubmission resumes.
    RemoveAll(fs::path(dir) / "status");
    CreateDirectories((fs::path(dir) / "status").string());
    const int chunk_size = o.slurm_chunk_size;
    submission = Submission();
    submission.chunks = std::max(1, static_cast<int>((images_.size() + chunk_size - 1) / chunk_size));
    submission.tiles = o.slurm_num_tiles > 0 ? o.slurm_num_tiles : std::max(1, (submission.chunks + 3) / 4);
    std::vector<std::string> arguments = WithoutOption(o.arguments, "detach", false);
    arguments = WithoutOption(arguments, "slurm_chunk_size", true);
    arguments = WithoutOption(arguments, "slurm_num_tiles", true);
    arguments.push_back("--slurm_chunk_size");
    arguments.push_back(std::to_string(chunk_size));
    arguments.push_back("--slurm_num_tiles");
    arguments.push_back(std::to_string(submission.tiles));
    const std::string exe = (fs::path(ExecutableDir()) / "mvs2-pipeline").string();
    MVS2_CHECK(fs::is_regular_file(exe), exe << ": mvs2-pipeline not found beside the running program");
    std::string command = ShellQuote(exe);
    for (const std::string& argument : arguments) command += " " + ShellQuote(argument);
    const std::string cwd = fs::current_path().string();
    std::vector<std::string> extra = SplitString(o.slurm_args, ' ');
    extra.erase(std::remove(extra.begin(), extra.end(), std::string()), extra.end());
    std::string previous;
    std::ostringstream record;
    for (const Phase& phase : kPhases) {
      const std::string name = phase.name;
      const std::string logs = (fs::path(dir) / "logs").string();
      std::ostringstream script;
      script << "#!/bin/bash\n"
             << "# mvs2-pipeline --executor slurm, phase " << name << " (" << phase.what << ")\n"
             << "#SBATCH --job-name=mvs2-" << name << "\n"
             << "#SBATCH --output=" << logs << "/" << name << (phase.array ? "-%a" : "-0") << ".slurm.log\n"
             << "#SBATCH --chdir=" << cwd << "\n"
             << "set -u\n"
             << "index=${SLURM_ARRAY_TASK_ID:-0}\n"
             << "status=" << ShellQuote((fs::path(dir) / "status").string()) << "/" << name << "-$index\n"
             << "write_status() { printf '%s\\n' \"$1\" > \"$status.$$.new\" && mv -f \"$status.$$.new\" \"$status\"; }\n"
             << "code=1\n"
             << "for attempt in 1 2; do\n"
             << "  log=" << ShellQuote(logs) << "/" << name << "-$index.attempt$attempt.log\n"
             << "  start=$(date +%s.%N)\n"
             << "  " << command << " --slurm_task " << name << " --slurm_index \"$index\" > \"$log\" 2>&1 &\n"
             << "  pid=$!\n"
             << "  write_status \"running attempt=$attempt pid=$pid host=$(hostname) job=${SLURM_JOB_ID:-} "
                "start=$start log=$log\"\n"
             << "  wait $pid\n"
             << "  code=$?\n"
             << "  if [ $code -eq 0 ]; then\n"
             << "    write_status \"ok attempt=$attempt start=$start end=$(date +%s.%N) log=$log\"\n"
             << "    exit 0\n"
             << "  fi\n"
             << "  echo \"mvs2-pipeline: " << name << " task $index attempt $attempt failed (exit $code), log $log\"\n"
             << "done\n"
             << "write_status \"failed attempt=2 exit=$code start=$start end=$(date +%s.%N) log=$log\"\n"
             << "exit $code\n";
      const std::string script_path = (fs::path(dir) / (name + ".sh")).string();
      WriteTextFileAtomic(script_path, script.str());
      std::string sbatch = "sbatch --parsable";
      if (!o.slurm_partition.empty()) sbatch += " --partition=" + ShellQuote(o.slurm_partition);
      for (const std::string& argument : extra) sbatch += " " + ShellQuote(argument);
      if (phase.array) {
        const int first = FirstIndex(name), count = NumTasks(submission, name);
        sbatch += " --array=" + std::to_string(first) + "-" + std::to_string(first + count - 1);
      }
      if (!previous.empty()) sbatch += " --dependency=afterok:" + previous + " --kill-on-invalid-dep=yes";
      sbatch += " " + ShellQuote(script_path);
      int code = 0;
      const std::string output = Capture(sbatch, &code);
      std::string id = output.substr(0, output.find_first_not_of("0123456789"));
      if (code != 0 || id.empty()) {
        // Jobs submitted so far would wait for nothing or run alone.
        std::vector<std::string> submitted;
        for (const auto& [phase_name, job] : submission.jobs) submitted.push_back(job);
        if (!submitted.empty()) {
          int ignored = 0;
          Capture("scancel " + JoinStrings(submitted, " "), &ignored);
        }
        MVS2_THROW("sbatch failed for the " << name << " phase (exit " << code << "): " << FirstLine(output));
      }
      submission.jobs[name] = id;
      record << name << "=" << id << "\n";
      previous = id;
    }
    record << "chunks=" << submission.chunks << "\ntiles=" << submission.tiles << "\n";
    WriteTextFileAtomic((fs::path(dir) / "jobs").string(), record.str());
    ids.clear();
    for (const Phase& phase : kPhases) {
      const std::string& id = submission.jobs.at(phase.name);
      ids.push_back(id);
      log() << "mvs2-pipeline: submitted " << phase.name << " as Slurm job " << id;
      if (phase.array) log() << " (" << NumTasks(submission, phase.name) << " tasks)";
      log() << ": " << phase.what << std::endl;
    }
  }

  // One line per phase: its job, how many tasks are done, retried or failed.
  std::vector<std::string> failures;
  const auto phase_lines = [&](bool* all_ok) {
    std::vector<std::string> lines;
    failures.clear();
    *all_ok = true;
    for (const Phase& phase : kPhases) {
      const std::string name = phase.name;
      const int count = NumTasks(submission, name), first = FirstIndex(name);
      int ok = 0, running = 0;
      double work = 0.0, start = 0.0, end = 0.0, peak = 0.0;
      std::vector<std::string> retried;
      for (int i = first; i < first + count; ++i) {
        const TaskStatus status = ReadStatus(StatusPath(out_, name, i));
        if (status.state == "ok") {
          ++ok;
          const double s = std::atof(status.Field("start").c_str()), e = std::atof(status.Field("end").c_str());
          work += e - s;
          start = start == 0.0 ? s : std::min(start, s);
          end = std::max(end, e);
          if (status.Field("attempt") == "2") retried.push_back(TaskName(name, i));
          const std::string result = ResultPath(out_, name, i);
          std::error_code ec;
          if (fs::is_regular_file(result, ec)) {
            for (const std::string& line : SplitString(ReadFile(result), '\n')) {
              if (line.rfind("peak_memory_gb=", 0) == 0) peak = std::max(peak, std::atof(line.c_str() + 15));
            }
          }
        } else if (status.state == "running") {
          ++running;
        } else if (status.state == "failed") {
          failures.push_back(TaskName(name, i) + " failed twice (exit " + status.Field("exit") +
                             "), log: " + status.Field("log"));
        }
      }
      if (ok < count) *all_ok = false;
      std::ostringstream line;
      line << std::fixed << std::setprecision(1) << name << ": job " << submission.jobs[name] << ", " << ok << "/"
           << count << " done";
      if (running > 0) line << ", " << running << " running";
      if (ok == count && count > 0) {
        line << " in " << Progress::FormatDuration(end - start) << " (" << Progress::FormatDuration(work)
             << " of work";
        if (peak > 0) line << ", peak memory " << std::setprecision(2) << peak << " GB per task";
        line << ")";
      }
      if (!retried.empty()) line << "; retried once: " << JoinStrings(retried, ", ");
      lines.push_back(line.str());
    }
    return lines;
  };

  bool all_ok = false;
  std::vector<std::string> lines = phase_lines(&all_ok);
  if (o.detach && !all_ok) {
    summary_.detached = true;
    summary_.slurm = lines;
    return summary_;
  }
  const auto follow_start = std::chrono::steady_clock::now();
  std::string last;
  auto last_print = follow_start - std::chrono::hours(1);
  while (!all_ok) {
    if (!failures.empty()) {
      const std::vector<std::string> remaining = AliveJobs(ids);
      if (!remaining.empty()) {
        int ignored = 0;
        Capture("scancel " + JoinStrings(remaining, " "), &ignored);
      }
      break;
    }
    std::vector<std::string> held;
    if (AliveJobs(ids, &held).empty()) {
      lines = phase_lines(&all_ok);  // the last task may have finished since
      if (all_ok || !failures.empty()) continue;
      for (const Phase& phase : kPhases) {
        const int count = NumTasks(submission, phase.name), first = FirstIndex(phase.name);
        for (int i = first; i < first + count; ++i) {
          const TaskStatus status = ReadStatus(StatusPath(out_, phase.name, i));
          if (status.state == "ok" || status.state == "failed") continue;
          failures.push_back(TaskName(phase.name, i) + " ended without finishing (cancelled, killed or out of time)" +
                             (status.Field("log").empty() ? "" : ", log: " + status.Field("log")));
        }
      }
      break;
    }
    // A held job waits for a person (scontrol release) or for ever: said, instead of followed in silence.
    MVS2_CHECK(held.empty(), "Slurm holds job " << JoinStrings(held, ", ")
                                                << ": release it (scontrol release ID) or cancel it, then rerun this "
                                                   "command to follow or resubmit (logs: " << dir << "/logs)");
    const std::string now_line = JoinStrings(lines, "; ");
    const auto now = std::chrono::steady_clock::now();
    if (now_line != last || now - last_print > std::chrono::seconds(30)) {
      const double elapsed = std::chrono::duration<double>(now - follow_start).count();
      log() << "slurm: " << now_line << " (following " << Progress::FormatDuration(elapsed) << ")" << std::endl;
      last = now_line;
      last_print = now;
    }
    std::this_thread::sleep_for(std::chrono::duration<double>(o.slurm_poll_seconds));
    lines = phase_lines(&all_ok);
  }
  if (!failures.empty()) {
    for (const std::string& line : lines) log() << "slurm: " << line << std::endl;
    for (const std::string& failure : failures) log() << "slurm: " << failure << std::endl;
    MVS2_THROW(failures.size() << " Slurm task(s) did not finish after a retry: " << JoinStrings(failures, "; ", 3)
                               << " (rerun the same command to resubmit; the jobs resume)");
  }
  // Every stage is recorded by the jobs: a local run skips them all and gives the summary.
  std::vector<Stage> stages = BuildStages(fingerprint);
  MVS2_CHECK(AllRecorded(stages), out_ << ": the Slurm jobs finished but not every stage is recorded in "
                                       << out_ << "/.mvs2 (options changed meanwhile?): rerun to resubmit");
  PipelineSummary summary = RunLocally(fingerprint);
  summary.slurm = lines;
  return summary;
}

PipelineSummary Pipeline::RunSlurmTask() {
  const std::string& task = options_.slurm_task;
  const int index = options_.slurm_index;
  const auto start = std::chrono::steady_clock::now();
  const auto write_result = [&](const std::string& details) {
    rusage usage{};
    getrusage(RUSAGE_SELF, &usage);
    rusage children{};
    getrusage(RUSAGE_CHILDREN, &children);
    const double peak = std::max(usage.ru_maxrss, children.ru_maxrss) / (1024.0 * 1024.0);
    std::ostringstream text;
    text << "seconds=" << std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count()
         << "\npeak_memory_gb=" << peak << "\n" << details;
    const std::string path = ResultPath(out_, task, index);
    CreateDirectories(fs::path(path).parent_path().string());
    WriteTextFileAtomic(path, text.str());
  };
  if (task == "sfm" || task == "merge" || task == "report") {
    const std::string fingerprint = FingerprintPhotos(&images_, &summary_.skipped_files);
    summary_.num_input_images = static_cast<int>(images_.size());
    std::unique_ptr<FileLock> lock;
    PrepareOutput(fingerprint, &lock);
    std::vector<Stage> stages = BuildStages(fingerprint);
    if (task == "sfm") options_.stop_after = "align";
    if (task == "merge") options_.stop_after = "fusion";
    merge_tiles_ = task != "sfm";
    PipelineSummary summary = RunStages(stages);
    if (task == "sfm") {
      // The depth stage's start, once, before the chunks run at once: maps of other options removed.
      for (const Stage& stage : stages) {
        if (stage.name == "depth") PrepareDepthMaps(stage.options);
      }
    }
    write_result("images=" + std::to_string(summary.registered_images.size()) + "\n");
    return summary;
  }
  MVS2_CHECK(fs::is_directory(fs::path(out_) / "sparse"),
             out_ << "/sparse: no model; the " << task << " task runs after the sfm job");
  PipelineSummary summary;
  if (task == "depth_photometric" || task == "depth_geometric") {
    PatchMatchStereoOptions pms = DepthSettings();
    const int chunk = options_.slurm_chunk_size;
    MVS2_CHECK(chunk >= 1 && index >= 0, "--slurm_chunk_size and --slurm_index must be positive");
    pms.image_range = std::to_string(index * chunk) + ":" + std::to_string((index + 1) * chunk);
    pms.geom_consistency = task == "depth_geometric";
    const PatchMatchStereoSummary result = RunPatchMatchStereo(pms);
    summary.slurm.push_back(task + " chunk " + std::to_string(index) + " (" + pms.image_range + "): " +
                            std::to_string(result.num_images) + " depth maps (" + std::to_string(result.num_resumed) +
                            " resumed) in " + Progress::FormatDuration(result.seconds));
    write_result("images=" + std::to_string(result.num_images) + "\n");
  } else if (task == "fusion_tile") {
    StereoFusionOptions fusion = FusionSettings();
    fusion.output_path.clear();               // the tile's own files, fusion_tiles/tile-I-of-N.ply
    fusion.filters = fusion::PointFilterOptions();  // off: they run over the merged cloud, in the merge job
    fusion.tile_index = index;
    fusion.num_tiles = options_.slurm_num_tiles;
    const StereoFusionSummary result = RunStereoFusion(fusion);
    summary.slurm.push_back("fusion tile " + std::to_string(index) + "/" + std::to_string(fusion.num_tiles) + ": " +
                            std::to_string(result.num_points) + " points, " +
                            std::to_string(result.stats.num_views_outside_tile) + " of " +
                            std::to_string(result.num_images) + " views outside it, in " +
                            Progress::FormatDuration(result.stats.seconds));
    write_result("points=" + std::to_string(result.num_points) + "\nviews=" + std::to_string(result.num_images) +
                 "\nviews_outside=" + std::to_string(result.stats.num_views_outside_tile) + "\n");
  } else {
    MVS2_THROW("--slurm_task must be sfm, depth_photometric, depth_geometric, fusion_tile, merge or report, got '"
               << task << "'");
  }
  summary.task = true;  // a task's summary is its line
  return summary;
}

}  // namespace pipeline
}  // namespace mvs2
