#include "pipelines/training/train.h"

#include <atomic>
#include <chrono>
#include <csignal>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <memory>
#include <sstream>

#include "core/error.h"
#include "core/file_io.h"
#include "pipelines/training/training_report.h"

namespace fs = std::filesystem;

namespace mvs2 {
namespace train {

void TrainRunOptions::Check() const {
  MVS2_CHECK(iters > 0, "train: --iters must be positive, got " << iters);
  MVS2_CHECK(log_every > 0 && validate_every > 0, "train: --log_every and --validate_every must be positive");
  MVS2_CHECK(checkpoint_minutes > 0.0, "train: --checkpoint_minutes must be positive, got " << checkpoint_minutes);
  trainer.loss.Check();
  network::CheckTrainingSize(trainer.network, data.crop_width, data.crop_height);
}

namespace {

std::atomic<int> g_stop_signal{0};

extern "C" void OnStopSignal(int signal) { g_stop_signal.store(signal); }

void InstallStopHandlers() {
  struct sigaction action = {};
  action.sa_handler = OnStopSignal;
  sigemptyset(&action.sa_mask);
  sigaction(SIGINT, &action, nullptr);
  sigaction(SIGTERM, &action, nullptr);
}

std::string NowUtc() {
  const std::time_t now = std::time(nullptr);
  std::tm tm = {};
  gmtime_r(&now, &tm);
  char buffer[32];
  std::strftime(buffer, sizeof(buffer), "%Y-%m-%d %H:%M:%S UTC", &tm);
  return buffer;
}

std::string Hms(double seconds) {
  const int64_t s = static_cast<int64_t>(seconds);
  std::ostringstream out;
  out << s / 3600 << ":" << std::setw(2) << std::setfill('0') << (s / 60) % 60 << ":" << std::setw(2)
      << std::setfill('0') << s % 60;
  return out.str();
}

// Lines to stdout and, when given, appended to a log file.
class Logger {
 public:
  explicit Logger(const std::string& path) {
    if (path.empty()) return;
    if (fs::path(path).has_parent_path()) CreateDirectories(fs::path(path).parent_path().string());
    file_.open(path, std::ios::app);
    MVS2_CHECK(file_.good(), "train: cannot open the log " << path);
  }
  void Line(const std::string& line) {
    std::cout << line << std::endl;
    if (file_.is_open()) file_ << line << std::endl;
  }

 private:
  std::ofstream file_;
};

// The settings that change the maths; device and threads may differ between sessions of one run.
std::string MathsText(network::TrainerOptions options) {
  options.device = "";
  options.num_threads = 0;
  return options.ToText();
}

std::string FirstDifference(const std::string& a, const std::string& b) {
  std::istringstream ia(a), ib(b);
  std::string la, lb;
  while (true) {
    const bool ga = static_cast<bool>(std::getline(ia, la));
    const bool gb = static_cast<bool>(std::getline(ib, lb));
    if (!ga && !gb) return "";
    if (la != lb || ga != gb) return "'" + lb + "' in the state, '" + la + "' now";
  }
}

std::string DataOptionsText(const TrainDataOptions& o) {
  std::ostringstream out;
  out << "max_image_size=" << o.max_image_size << "\ncrop=" << o.crop_width << "x" << o.crop_height
      << "\nscale=[" << o.min_scale << ", " << o.max_scale << "]\nnum_views=" << o.num_views
      << "\nneighbor_pool=" << o.neighbor_pool << "\ncolour_jitter=" << (o.colour_jitter ? 1 : 0)
      << " (brightness " << o.brightness_jitter << ", contrast " << o.contrast_jitter << ", saturation "
      << o.saturation_jitter << ", per-view gain " << o.view_gain_jitter << ")\nmax_view_angle_deg="
      << o.max_view_angle_deg << "\nvalidation_max_size=" << o.validation_max_size << "\nseed=" << o.seed << "\n";
  return out.str();
}

}  // namespace

int RunTraining(TrainRunOptions o) {
  o.Check();
  const std::vector<std::string>& workspaces = o.workspaces;
  const std::vector<std::string>& val_workspaces = o.val_workspaces;
  const std::string& out = o.out;
  const std::string& log_path = o.log_path;
  std::string resume = o.resume, report_path = o.report_path;
  const int64_t iters = o.iters;
  const double checkpoint_minutes = o.checkpoint_minutes;
  const int log_every = o.log_every, validate_every = o.validate_every, val_groups = o.val_groups;
  const int64_t lr_decay_every = o.lr_decay_every;
  network::TrainerOptions& t = o.trainer;
  const TrainDataOptions& d = o.data;
  const std::string device = t.device;
  const int threads = t.num_threads;

  const std::string name = fs::path(out).stem().string();
  const std::string state_path = out + ".state";
  if (report_path.empty()) report_path = "docs/training/" + name + ".md";
  if (fs::path(out).has_parent_path()) CreateDirectories(fs::path(out).parent_path().string());

  Logger log(log_path);
  std::ostringstream data_log;
  const auto load_start = std::chrono::steady_clock::now();
  TrainDataOptions train_options = d;
  train_options.load_ground_truth = false;
  TrainData data(workspaces, train_options, &data_log);
  std::unique_ptr<TrainData> val_data;
  std::vector<network::TrainingGroup> val;
  if (!val_workspaces.empty()) {
    val_data = std::make_unique<TrainData>(val_workspaces, d, &data_log);
    val = val_data->ValidationGroups(val_groups);
    MVS2_CHECK(!val.empty(), "train: no --val_workspace has ground truth (gt/depth/)");
  }
  std::istringstream data_lines(data_log.str());
  for (std::string line; std::getline(data_lines, line);) log.Line(line);
  log.Line("train: data loaded in " +
           std::to_string(std::chrono::duration<double>(std::chrono::steady_clock::now() - load_start).count()) +
           " s: " + std::to_string(data.num_references()) + " reference views (one epoch), " +
           std::to_string(val.size()) + " validation groups");
  t.lr_decay_every = lr_decay_every > 0 ? lr_decay_every : 2 * data.num_references();

  std::unique_ptr<network::Trainer> trainer;
  if (resume.empty() && fs::exists(state_path)) resume = state_path;
  if (!resume.empty()) {
    const network::TrainerOptions saved = network::Trainer::ReadStateOptions(resume);
    const std::string difference = FirstDifference(MathsText(t), MathsText(saved));
    MVS2_CHECK(difference.empty(), "train: state " << resume << " was saved with other settings (" << difference
                                                   << "): rerun with the same flags, or delete it to start over");
    trainer = network::Trainer::Resume(resume, device, threads);
    log.Line("train: resumed " + resume + " at iteration " + std::to_string(trainer->iteration()));
  } else {
    trainer = std::make_unique<network::Trainer>(t);
    log.Line("train: new run, state " + state_path);
  }

  TrainingReport report;
  report.name = name;
  report.command_line = o.command_line;
  report.started_utc = NowUtc();
  report.target_iterations = iters;
  report.checkpoint_path = out;
  report.state_path = state_path;
  report.trainer_options = trainer->options().ToText();
  report.data_options = DataOptionsText(d);
  report.training_data = data.workspaces();
  if (val_data) report.validation_data = val_data->workspaces();
  for (const std::string& w : workspaces) {
    if (fs::path(w).filename() == "mary_rose" || fs::path(w).parent_path().filename() == "mary_rose") {
      report.notes.push_back(
          "Credit: the `mary_rose` photographs (Mary Rose wooden tankard) are by Mark Boss, GitHub `vork/maryRose` "
          "@ 807bff05487ffeb53e8dd2400c18e72581117df3, licensed CC BY 4.0 "
          "(https://creativecommons.org/licenses/by/4.0/); images downscaled, poses converted from its "
          "poses_bounds.npy (see shared/data/train/README.md).");
    }
  }
  auto save_all = [&](const std::string& status) {
    trainer->SaveState(state_path);
    trainer->ExportCheckpoint(out);
    report.status = status;
    report.updated_utc = NowUtc();
    report.iterations = trainer->iteration();
    report.losses = trainer->loss_history();
    report.validation = trainer->validation_history();
    double seconds = 0.0;
    for (const auto& r : report.losses) seconds += r.seconds;
    for (const auto& v : report.validation) seconds += v.seconds;
    report.elapsed_seconds = seconds;
    WriteTrainingReport(report_path, report);
  };
  auto validate = [&] {
    const network::ValidationResult v = trainer->Validate(val);
    std::ostringstream line;
    line << "[" << trainer->iteration() << "/" << iters << "] validation: Abs Rel " << std::fixed
         << std::setprecision(4) << v.abs_rel << ", delta<1.25 " << v.delta_125 << " over " << v.num_pixels
         << " pixels of " << v.num_groups << " groups in " << std::setprecision(1) << v.seconds << " s";
    log.Line(line.str());
  };

  InstallStopHandlers();
  const auto session_start = std::chrono::steady_clock::now();
  auto last_checkpoint = session_start;
  const int64_t first = trainer->iteration();
  if (!val.empty() && first == 0) validate();
  double window_seconds = 0.0, forward_seconds = 0.0, loss_seconds = 0.0, backward_seconds = 0.0;
  int window_count = 0;
  while (trainer->iteration() < iters && g_stop_signal.load() == 0) {
    const int64_t it = trainer->iteration();
    const auto step_start = std::chrono::steady_clock::now();
    const network::TrainingGroup group = data.Sample(it);
    const network::LossValues losses = trainer->Step(group);
    window_seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - step_start).count();
    ++window_count;
    const int64_t done = trainer->iteration();
    const network::LossRecord& record = trainer->loss_history().back();
    forward_seconds += record.forward_seconds;
    loss_seconds += record.loss_seconds;
    backward_seconds += record.backward_seconds;
    if (done % log_every == 0 || done == iters) {
      const double per_it = window_seconds / window_count;
      const double session = std::chrono::duration<double>(std::chrono::steady_clock::now() - session_start).count();
      const double eta = session / static_cast<double>(done - first) * static_cast<double>(iters - done);
      std::ostringstream line;
      line << "[" << done << "/" << iters << "]";
      for (const auto& term : losses) line << " " << term.first << " " << std::setprecision(4) << term.second;
      line << " | lr " << std::setprecision(3) << network::LearningRateAt(trainer->options(), it) << " | "
           << std::fixed << std::setprecision(2) << per_it << " s/it, " << 1.0 / per_it << " it/s | ETA "
           << Hms(eta) << " (forward " << forward_seconds / window_count << ", loss " << loss_seconds / window_count
           << ", backward " << backward_seconds / window_count << ")";
      log.Line(line.str());
      forward_seconds = loss_seconds = backward_seconds = 0.0;
      window_seconds = 0.0;
      window_count = 0;
    }
    if (!val.empty() && (done % validate_every == 0 || done == iters)) validate();
    const double since = std::chrono::duration<double>(std::chrono::steady_clock::now() - last_checkpoint).count();
    if (since >= 60.0 * checkpoint_minutes && done < iters) {
      save_all("running");
      last_checkpoint = std::chrono::steady_clock::now();
      log.Line("[" + std::to_string(done) + "/" + std::to_string(iters) + "] checkpoint: " + state_path + ", " + out +
               ", " + report_path);
    }
  }
  const int signal = g_stop_signal.load();
  if (signal != 0) {
    const std::string what = signal == SIGINT ? "SIGINT" : signal == SIGTERM ? "SIGTERM" : std::to_string(signal);
    save_all("interrupted (" + what + ") at iteration " + std::to_string(trainer->iteration()));
    log.Line("train: " + what + " at iteration " + std::to_string(trainer->iteration()) + ": state saved to " +
             state_path + "; rerun the same command to resume");
    return 128 + signal;
  }
  save_all("finished");
  log.Line("train: finished " + std::to_string(trainer->iteration()) + " iterations: " + out + " (state " + state_path +
           ", report " + report_path + ")");
  return 0;
}

}  // namespace train
}  // namespace mvs2
