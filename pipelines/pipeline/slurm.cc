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
// to report, follow or resubmit. A task whose job Slurm itself ended (time limit, scancel, a lost node,
// preemption, memory) is submitted once more by the follower, and the later phases again after it
// (resubmit_ended in RunOnSlurm; docs/PIPELINE.md, "A job that Slurm ends").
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

// The job ids of a submission, OUT/.mvs2/slurm/jobs: "PHASE=ID" lines (the phase's job or array; a phase
// submitted again after a resubmitted task has its new id), "chunks=C" and "tiles=T", and per task that the
// follower resubmitted after Slurm ended its job, "retry.PHASE-I=ID" (the new job, an array of the resubmitted
// tasks for array phases) and "ended.PHASE-I=how Slurm ended the first job, its log".
struct Submission {
  std::map<std::string, std::string> jobs;
  std::map<std::string, std::string> retries, ended;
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
    } else if (key.rfind("retry.", 0) == 0) {
      submission.retries[key.substr(6)] = value;
    } else if (key.rfind("ended.", 0) == 0) {
      submission.ended[key.substr(6)] = value;
    } else {
      submission.jobs[key] = value;
    }
  }
  return submission;
}

void WriteSubmission(const std::string& out, const Submission& submission) {
  std::ostringstream record;
  for (const auto& [phase, id] : submission.jobs) record << phase << "=" << id << "\n";
  record << "chunks=" << submission.chunks << "\ntiles=" << submission.tiles << "\n";
  for (const auto& [task, id] : submission.retries) record << "retry." << task << "=" << id << "\n";
  for (const auto& [task, how] : submission.ended) record << "ended." << task << "=" << how << "\n";
  WriteTextFileAtomic((fs::path(SlurmDir(out)) / "jobs").string(), record.str());
}

// Every job id of a submission, the resubmissions' included.
std::vector<std::string> JobIds(const Submission& submission) {
  std::vector<std::string> ids;
  for (const auto& [phase, id] : submission.jobs) ids.push_back(id);
  for (const auto& [task, id] : submission.retries) {
    if (std::find(ids.begin(), ids.end(), id) == ids.end()) ids.push_back(id);
  }
  return ids;
}

int NumTasks(const Submission& submission, const std::string& phase) {
  if (phase == "fusion_tile") return submission.tiles;
  if (phase.rfind("depth_", 0) == 0) return submission.chunks;
  return 1;
}

// Task `index` of `phase` as squeue and sbatch --dependency name it: "ID_I" for an element of an array, "ID" for
// a single job; ID is the task's resubmission when it has one.
std::string TaskJob(const Submission& submission, const std::string& phase, int index, bool array) {
  const auto retry = submission.retries.find(phase + "-" + std::to_string(index));
  const std::string id = retry != submission.retries.end() ? retry->second : submission.jobs.at(phase);
  return array ? id + "_" + std::to_string(index) : id;
}

// The jobs and array elements ("ID" or "ID_I", as TaskJob) of `ids` that Slurm still has queued, running or
// completing (squeue -r; purged and finished jobs are not listed). With `held`, also "ID (REASON)" of those
// pending for a reason no scheduling ends: held by a user or an admin, or after a launch failure (a node's
// problem, "launch failed requeued held").
std::vector<std::string> AliveJobs(const std::vector<std::string>& ids, std::vector<std::string>* held = nullptr) {
  if (ids.empty()) return {};
  int code = 0;
  const std::string output = Capture("squeue -r -h -o '%i|%T|%r' -j " + JoinStrings(ids, ","), &code);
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

// How Slurm ended a job that it no longer runs ("ID" or "ID_I"): its state from the accounting (sacct: TIMEOUT,
// CANCELLED by UID, OUT_OF_MEMORY, NODE_FAIL, PREEMPTED, ...) where the cluster keeps one, else from the
// controller's memory of finished jobs (scontrol show job, for MinJobAge seconds), else unknown.
std::string HowSlurmEnded(const std::string& job) {
  int code = 0;
  std::string output = Capture("sacct -n -P -X -o State,ExitCode -j " + job, &code);
  if (code == 0) {
    const std::vector<std::string> lines = SplitString(output, '\n');
    const std::vector<std::string> fields = lines.empty() ? std::vector<std::string>() : SplitString(lines[0], '|');
    if (!fields.empty() && !fields[0].empty()) {
      return fields[0] + (fields.size() > 1 && !fields[1].empty() ? ", exit " + fields[1] : "") + ", per sacct";
    }
  }
  output = Capture("scontrol -o show job " + job, &code);
  if (code == 0) {
    std::string state, reason, exit;
    std::istringstream words(output);
    std::string word;
    while (words >> word) {
      if (word.rfind("JobState=", 0) == 0) state = word.substr(9);
      if (word.rfind("Reason=", 0) == 0) reason = word.substr(7);
      if (word.rfind("ExitCode=", 0) == 0) exit = word.substr(9);
    }
    if (!state.empty()) {
      return state + (reason.empty() || reason == "None" ? "" : ", reason " + reason) +
             (exit.empty() ? "" : ", exit " + exit) + ", per scontrol; no accounting";
    }
  }
  return "state unknown: Slurm no longer knows the job and keeps no accounting";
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
  for (const char* program : {"sbatch", "squeue", "scancel", "scontrol"}) {
    MVS2_CHECK(OnPath(program), "--executor slurm: " << program << " not found on PATH (Slurm's client commands)");
  }
  const std::vector<std::string> extra = SplitShellWords(o.slurm_args, "--slurm_args");
  {
    // OUT as a local run prepares it (the photos' fingerprint, --overwrite), then the lock goes to the jobs.
    std::unique_ptr<FileLock> lock;
    PrepareOutput(fingerprint, &lock);
  }
  const std::string dir = SlurmDir(out_);
  const std::string logs = (fs::path(dir) / "logs").string();
  for (const char* sub : {"status", "logs", "results"}) CreateDirectories((fs::path(dir) / sub).string());
  FileLock follow_lock((fs::path(dir) / "lock").string());
  MVS2_CHECK(follow_lock.TryLock(), out_ << ": another mvs2-pipeline is submitting or following this folder's Slurm "
                                            "jobs (" << follow_lock.path() << " is locked)");

  // sbatch of a phase's script: the array elements `array` (none for a single job), after the jobs or array
  // elements `after` (--dependency=afterok, --kill-on-invalid-dep=yes: a job that can never start is cancelled
  // by Slurm instead of waiting for ever), Slurm's output in `output` (else the script's own), the script's
  // first attempt numbered `first_attempt`. The job id, or an error with sbatch's message.
  const auto submit = [&](const std::string& name, const std::string& array, const std::vector<std::string>& after,
                          const std::string& output, int first_attempt) {
    std::string sbatch = "sbatch --parsable";
    if (!o.slurm_partition.empty()) sbatch += " --partition=" + ShellQuote(o.slurm_partition);
    for (const std::string& argument : extra) sbatch += " " + ShellQuote(argument);
    if (!array.empty()) sbatch += " --array=" + array;
    if (!output.empty()) sbatch += " --output=" + ShellQuote(output);
    if (!after.empty()) sbatch += " --dependency=afterok:" + JoinStrings(after, ":") + " --kill-on-invalid-dep=yes";
    sbatch += " " + ShellQuote((fs::path(dir) / (name + ".sh")).string()) + " " + std::to_string(first_attempt);
    int code = 0;
    const std::string text = Capture(sbatch, &code);
    const std::string id = text.substr(0, text.find_first_not_of("0123456789"));
    MVS2_CHECK(code == 0 && !id.empty(), "sbatch failed for the " << name << " phase (exit " << code
                                                                   << "): " << FirstLine(text));
    return id;
  };

  Submission submission = ReadSubmission(out_);
  std::vector<std::string> alive = AliveJobs(JobIds(submission));
  const auto finished_before = [&]() {
    if (ReadStatus(StatusPath(out_, "report", 0)).state != "ok") return false;
    std::vector<Stage> stages = BuildStages(fingerprint);
    return AllRecorded(stages);
  };
  if (!alive.empty()) {
    log() << "mvs2-pipeline: " << alive.size() << " Slurm job(s) of an earlier submission still queued or running ("
          << JoinStrings(alive, ", ", 8) << "): following them" << std::endl;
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
    std::string previous;
    for (const Phase& phase : kPhases) {
      const std::string name = phase.name;
      // The script's argument is its first attempt's number: 1, or 3 when the follower resubmits the task
      // after Slurm ended its job, so that every attempt keeps its own log.
      std::ostringstream script;
      script << "#!/bin/bash\n"
             << "# mvs2-pipeline --executor slurm, phase " << name << " (" << phase.what << ")\n"
             << "#SBATCH --job-name=mvs2-" << name << "\n"
             << "#SBATCH --output=" << logs << "/" << name << (phase.array ? "-%a" : "-0") << ".slurm.log\n"
             << "#SBATCH --chdir=" << cwd << "\n"
             << "set -u\n"
             << "index=${SLURM_ARRAY_TASK_ID:-0}\n"
             << "first=${1:-1}\n"
             // As squeue and scancel name it: an array element's own job id is refused by scancel.
             << "job=${SLURM_JOB_ID:-}\n"
             << "if [ -n \"${SLURM_ARRAY_JOB_ID:-}\" ]; then job=${SLURM_ARRAY_JOB_ID}_${SLURM_ARRAY_TASK_ID}; fi\n"
             << "status=" << ShellQuote((fs::path(dir) / "status").string()) << "/" << name << "-$index\n"
             << "write_status() { printf '%s\\n' \"$1\" > \"$status.$$.new\" && mv -f \"$status.$$.new\" \"$status\"; }\n"
             << "code=1\n"
             << "for attempt in $first $((first + 1)); do\n"
             << "  log=" << ShellQuote(logs) << "/" << name << "-$index.attempt$attempt.log\n"
             << "  start=$(date +%s.%N)\n"
             << "  " << command << " --slurm_task " << name << " --slurm_index \"$index\" > \"$log\" 2>&1 &\n"
             << "  pid=$!\n"
             << "  write_status \"running attempt=$attempt pid=$pid host=$(hostname) job=$job "
                "start=$start log=$log\"\n"
             << "  wait $pid\n"
             << "  code=$?\n"
             << "  if [ $code -eq 0 ]; then\n"
             << "    write_status \"ok attempt=$attempt start=$start end=$(date +%s.%N) log=$log\"\n"
             << "    exit 0\n"
             << "  fi\n"
             << "  echo \"mvs2-pipeline: " << name << " task $index attempt $attempt failed (exit $code), log $log\"\n"
             << "done\n"
             << "write_status \"failed attempt=$attempt exit=$code start=$start end=$(date +%s.%N) log=$log\"\n"
             << "exit $code\n";
      WriteTextFileAtomic((fs::path(dir) / (name + ".sh")).string(), script.str());
      std::string array;
      if (phase.array) {
        const int first = FirstIndex(name), count = NumTasks(submission, name);
        array = std::to_string(first) + "-" + std::to_string(first + count - 1);
      }
      try {
        previous = submit(name, array, previous.empty() ? std::vector<std::string>() : std::vector{previous}, "", 1);
      } catch (const std::exception&) {
        // Jobs submitted so far would wait for nothing or run alone.
        const std::vector<std::string> submitted = JobIds(submission);
        if (!submitted.empty()) {
          int ignored = 0;
          Capture("scancel " + JoinStrings(submitted, " "), &ignored);
        }
        throw;
      }
      submission.jobs[name] = previous;
    }
    WriteSubmission(out_, submission);
    for (const Phase& phase : kPhases) {
      log() << "mvs2-pipeline: submitted " << phase.name << " as Slurm job " << submission.jobs.at(phase.name);
      if (phase.array) log() << " (" << NumTasks(submission, phase.name) << " tasks)";
      log() << ": " << phase.what << std::endl;
    }
  }

  // One line per phase: its job, how many tasks are done, retried, resubmitted or failed.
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
      std::vector<std::string> retried, resubmitted;
      for (int i = first; i < first + count; ++i) {
        const TaskStatus status = ReadStatus(StatusPath(out_, name, i));
        const std::string task = name + "-" + std::to_string(i);
        if (status.state == "ok") {
          ++ok;
          const double s = std::atof(status.Field("start").c_str()), e = std::atof(status.Field("end").c_str());
          work += e - s;
          start = start == 0.0 ? s : std::min(start, s);
          end = std::max(end, e);
          const int attempt = std::atoi(status.Field("attempt").c_str());
          if (attempt % 2 == 0) retried.push_back(TaskName(name, i));
          if (submission.retries.count(task) != 0) {
            const auto ended = submission.ended.find(task);
            resubmitted.push_back(TaskName(name, i) + " (Slurm ended job " +
                                  (ended == submission.ended.end() ? "?" : ended->second) + ")");
          }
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
      if (!resubmitted.empty()) line << "; resubmitted once: " << JoinStrings(resubmitted, ", ");
      lines.push_back(line.str());
    }
    return lines;
  };

  // Tasks whose job Slurm ended before the task did (time limit, scancel, a lost node, preemption, out of memory:
  // the script never wrote "ok" or "failed"), in the first phase that has any: the later phases' tasks were
  // waiting on them (afterok) and were cancelled with them. Each such task is submitted again once (a job of its
  // own, an array of them for an array phase), after the previous phase's unfinished tasks, and every later
  // phase is cancelled and submitted again after the phase before it, so that nothing starts before the
  // resubmitted task is done. A task whose resubmission ends the same way is a failure. `alive` is squeue's
  // answer from before the status files were read, so a task that finished in between reads "ok", not dead.
  const auto resubmit_ended = [&](const std::vector<std::string>& alive_now) {
    const auto unfinished = [&](size_t p) {
      std::vector<std::string> jobs;
      const std::string name = kPhases[p].name;
      const int count = NumTasks(submission, name), first = FirstIndex(name);
      for (int i = first; i < first + count; ++i) {
        if (ReadStatus(StatusPath(out_, name, i)).state != "ok") {
          jobs.push_back(TaskJob(submission, name, i, kPhases[p].array));
        }
      }
      return jobs;
    };
    for (size_t p = 0; p < std::size(kPhases); ++p) {
      const std::string name = kPhases[p].name;
      const bool array = kPhases[p].array;
      const int count = NumTasks(submission, name), first = FirstIndex(name);
      std::vector<int> again;
      bool ended = false;
      for (int i = first; i < first + count; ++i) {
        const TaskStatus status = ReadStatus(StatusPath(out_, name, i));
        if (status.state == "ok" || status.state == "failed") continue;
        const std::string job = TaskJob(submission, name, i, array);
        if (std::find(alive_now.begin(), alive_now.end(), job) != alive_now.end()) continue;
        ended = true;
        const std::string task = name + "-" + std::to_string(i);
        const std::string slurm_log = logs + "/" + name + "-" + std::to_string(array ? i : 0) +
                                      (submission.retries.count(task) != 0 ? ".retry" : "") + ".slurm.log";
        const std::string log_path = status.state == "running" ? status.Field("log") : slurm_log;
        const std::string how = job + ": " + HowSlurmEnded(job);
        if (submission.retries.count(task) != 0) {
          failures.push_back(TaskName(name, i) + " ended without finishing twice (Slurm ended job " + how +
                             ", and before it job " + submission.ended[task] + "), log: " + log_path);
          continue;
        }
        log() << "slurm: Slurm ended job " << how << " before " << TaskName(name, i)
              << " finished: submitting it once more" << std::endl;
        submission.ended[task] = how;
        again.push_back(i);
      }
      if (!ended) continue;
      if (!failures.empty()) return;
      std::vector<std::string> indices;
      for (const int i : again) indices.push_back(std::to_string(i));
      if (!again.empty()) {
        const std::vector<std::string> after = p == 0 ? std::vector<std::string>() : unfinished(p - 1);
        const std::string output = logs + "/" + name + (array ? "-%a" : "-0") + ".retry.slurm.log";
        const std::string id = submit(name, array ? JoinStrings(indices, ",") : "", after, output, 3);
        for (const int i : again) {
          const std::string task = name + "-" + std::to_string(i);
          submission.retries[task] = id;
          WriteTextFileAtomic(StatusPath(out_, name, i), "resubmitted job=" + id + "\n");
        }
        WriteSubmission(out_, submission);  // a follower that dies now leaves the new job known to the next one
        log() << "slurm: resubmitted " << name << (array ? " task(s) " + JoinStrings(indices, ",") : "")
              << " as Slurm job " << id << std::endl;
      }
      // The later phases: cancelled (Slurm cancels them too, as their dependency failed) and submitted again.
      std::vector<std::string> later;
      for (size_t q = p + 1; q < std::size(kPhases); ++q) later.push_back(submission.jobs.at(kPhases[q].name));
      for (auto it = submission.retries.begin(); it != submission.retries.end();) {
        const std::string phase = it->first.substr(0, it->first.rfind('-'));
        bool is_later = false;
        for (size_t q = p + 1; q < std::size(kPhases); ++q) is_later = is_later || phase == kPhases[q].name;
        if (is_later) {
          later.push_back(it->second);
          submission.ended.erase(it->first);
          it = submission.retries.erase(it);
        } else {
          ++it;
        }
      }
      if (!later.empty()) {
        int ignored = 0;
        Capture("scancel " + JoinStrings(later, " "), &ignored);
      }
      std::vector<std::string> after = unfinished(p);
      for (size_t q = p + 1; q < std::size(kPhases); ++q) {
        const std::string later_name = kPhases[q].name;
        const int later_first = FirstIndex(later_name), later_count = NumTasks(submission, later_name);
        for (int i = later_first; i < later_first + later_count; ++i) RemoveAll(StatusPath(out_, later_name, i));
        const std::string array_spec = kPhases[q].array ? std::to_string(later_first) + "-" +
                                                              std::to_string(later_first + later_count - 1)
                                                        : "";
        const std::string id = submit(later_name, array_spec, after, "", 1);
        submission.jobs[later_name] = id;
        log() << "slurm: submitted " << later_name << " again as Slurm job " << id << " (after the resubmitted task)"
              << std::endl;
        after = {id};
      }
      WriteSubmission(out_, submission);
      return;  // the later phases' tasks waited on these: they are submitted again, not ended
    }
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
    if (failures.empty()) {
      std::vector<std::string> held;
      alive = AliveJobs(JobIds(submission), &held);
      lines = phase_lines(&all_ok);  // after squeue: see resubmit_ended
      if (all_ok) break;
      if (failures.empty()) resubmit_ended(alive);
      if (failures.empty()) {
        // A held job waits for a person (scontrol release) or for ever: said, instead of followed in silence.
        MVS2_CHECK(held.empty(), "Slurm holds job " << JoinStrings(held, ", ")
                                                    << ": release it (scontrol release ID) or cancel it, then rerun "
                                                       "this command to follow or resubmit (logs: " << dir << "/logs)");
      }
    }
    if (!failures.empty()) {
      const std::vector<std::string> remaining = AliveJobs(JobIds(submission));
      if (!remaining.empty()) {
        // Job ids, not elements: the arrays' pending elements are cancelled with their array.
        std::vector<std::string> jobs;
        for (const std::string& job : remaining) {
          const std::string id = job.substr(0, job.find('_'));
          if (std::find(jobs.begin(), jobs.end(), id) == jobs.end()) jobs.push_back(id);
        }
        int ignored = 0;
        Capture("scancel " + JoinStrings(jobs, " "), &ignored);
      }
      break;
    }
    const std::string now_line = JoinStrings(lines, "; ");
    const auto now = std::chrono::steady_clock::now();
    if (now_line != last || now - last_print > std::chrono::seconds(30)) {
      const double elapsed = std::chrono::duration<double>(now - follow_start).count();
      log() << "slurm: " << now_line << " (following " << Progress::FormatDuration(elapsed) << ")" << std::endl;
      last = now_line;
      last_print = now;
    }
    std::this_thread::sleep_for(std::chrono::duration<double>(o.slurm_poll_seconds));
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
