// `mvs2 train`: unsupervised training of the MVS2 network on COLMAP workspaces (docs/training/README.md).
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
#include <string>
#include <vector>

#include <boost/program_options.hpp>

#include "core/error.h"
#include "core/file_io.h"
#include "core/startup.h"
#include "network/training.h"
#include "pipelines/command.h"
#include "pipelines/network_commands.h"
#include "pipelines/train_data.h"
#include "pipelines/training_report.h"

namespace po = boost::program_options;
namespace fs = std::filesystem;

namespace mvs2 {
namespace cli {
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

std::string DataOptionsText(const train::TrainDataOptions& o) {
  std::ostringstream out;
  out << "max_image_size=" << o.max_image_size << "\ncrop=" << o.crop_width << "x" << o.crop_height
      << "\nscale=[" << o.min_scale << ", " << o.max_scale << "]\nnum_views=" << o.num_views
      << "\nneighbor_pool=" << o.neighbor_pool << "\ncolour_jitter=" << (o.colour_jitter ? 1 : 0)
      << " (brightness " << o.brightness_jitter << ", contrast " << o.contrast_jitter << ", saturation "
      << o.saturation_jitter << ", per-view gain " << o.view_gain_jitter << ")\nmax_view_angle_deg="
      << o.max_view_angle_deg << "\nvalidation_max_size=" << o.validation_max_size << "\nseed=" << o.seed << "\n";
  return out.str();
}

int RunTrain(int argc, char** argv) {
  InitProcess();
  std::vector<std::string> workspaces, val_workspaces;
  std::string out, resume, crop = "160x128", log_path, report_path, device = "cpu";
  int64_t iters = 100000;
  double checkpoint_minutes = 10.0;
  int threads = -1, log_every = 10, validate_every = 500, val_groups = 8;
  uint64_t seed = 1;
  int64_t lr_decay_every = 0;
  std::string loss_name = "full";
  network::TrainerOptions t;
  t.network.num_depths = 48;
  train::TrainDataOptions d;
  po::options_description options("Options");
  // clang-format off
  options.add_options()
      ("workspace", po::value<std::vector<std::string>>(&workspaces)->required(),
       "training workspace (images/ + sparse/); repeat for several")
      ("val_workspace", po::value<std::vector<std::string>>(&val_workspaces),
       "validation workspace with gt/depth (mvs2 synth output); repeat for several")
      ("out", po::value<std::string>(&out)->required(), "the checkpoint to write, e.g. models/NAME.pt")
      ("iters", po::value<int64_t>(&iters)->default_value(iters), "total iterations (one group each)")
      ("resume", po::value<std::string>(&resume), "trainer state to resume (default: OUT.state when it exists)")
      ("crop", po::value<std::string>(&crop)->default_value(crop), "training crop WxH (multiples of 4)")
      ("num_depths", po::value<int>(&t.network.num_depths)->default_value(t.network.num_depths), "depth planes D")
      ("checkpoint_minutes", po::value<double>(&checkpoint_minutes)->default_value(checkpoint_minutes),
       "save state, checkpoint and report every M minutes")
      ("threads", po::value<int>(&threads)->default_value(threads), "LibTorch threads, -1 = all cores")
      ("device", po::value<std::string>(&device)->default_value(device), "cpu, cuda or cuda:K")
      ("seed", po::value<uint64_t>(&seed)->default_value(seed), "seed of the weights and of the data sampling")
      ("log", po::value<std::string>(&log_path), "also append the log lines to this file")
      ("report", po::value<std::string>(&report_path), "training report (default docs/training/NAME.md)")
      ("log_every", po::value<int>(&log_every)->default_value(log_every), "log the losses every N iterations")
      ("validate_every", po::value<int>(&validate_every)->default_value(validate_every),
       "validate every N iterations (with --val_workspace)")
      ("val_groups", po::value<int>(&val_groups)->default_value(val_groups), "validation groups per val workspace")
      ("max_image_size", po::value<int>(&d.max_image_size)->default_value(d.max_image_size),
       "cached images are downscaled to this max size")
      ("min_scale", po::value<double>(&d.min_scale)->default_value(d.min_scale), "smallest random scale before cropping")
      ("max_scale", po::value<double>(&d.max_scale)->default_value(d.max_scale), "largest random scale before cropping")
      ("colour_jitter", po::value<bool>(&d.colour_jitter)->default_value(d.colour_jitter), "random colour jitter (1/0)")
      ("view_gain_jitter", po::value<double>(&d.view_gain_jitter)->default_value(d.view_gain_jitter),
       "extra per-view gain jitter")
      ("validation_max_size", po::value<int>(&d.validation_max_size)->default_value(d.validation_max_size),
       "validation images are downscaled to this max size")
      ("lr", po::value<double>(&t.learning_rate)->default_value(t.learning_rate), "RMSprop learning rate")
      ("lr_decay", po::value<double>(&t.lr_decay)->default_value(t.lr_decay), "learning-rate factor per period")
      ("lr_decay_every", po::value<int64_t>(&lr_decay_every)->default_value(0),
       "iterations per decay period; 0 = 2 epochs (2 x reference views), as in the paper")
      ("grad_clip", po::value<double>(&t.grad_clip_norm)->default_value(t.grad_clip_norm), "gradient-norm clip, 0 = off")
      ("loss", po::value<std::string>(&loss_name)->default_value(loss_name),
       "loss set: full, no_consistency, bc_only or cc_only (the paper's ablations; network/loss_options.h)")
      ("use_unary", po::value<bool>(), "override: unary view-synthesis term L_u (1/0)")
      ("use_smoothness", po::value<bool>(), "override: edge-aware smoothness L_s (1/0)")
      ("use_image_consistency", po::value<bool>(), "override: cross-view image consistency L_m (1/0)")
      ("use_depth_consistency", po::value<bool>(), "override: cross-view depth consistency L_d (1/0)")
      ("use_brightness_consistency", po::value<bool>(), "override: multi-view brightness consistency L_b (1/0)")
      ("smoothness_weight", po::value<double>(), "override: w_s")
      ("inverse_depth", po::value<bool>(&t.network.inverse_depth)->default_value(t.network.inverse_depth),
       "planes uniform in inverse depth (1/0)")
      ("spn_iterations", po::value<int>(&t.network.spn_iterations)->default_value(t.network.spn_iterations),
       "SPN refinement steps; 0 = no SPN (the paper's Table 2 (a) ablation)")
      ("reference_features", po::value<bool>(&t.network.reference_features)->default_value(t.network.reference_features),
       "cost volume with the reference's features (1) or the variance only (0, Table 2 (b))");
  // clang-format on
  po::variables_map vm;
  if (!ParseCommandLine(argc, argv,
                        "Usage: mvs2 train --workspace W [--workspace W2 ...] [--val_workspace V ...] --out models/NAME.pt\n"
                        "                  [--iters N] [--resume STATE] [--crop WxH] [--num_depths D] [--threads T] ...\n"
                        "Unsupervised training (RMSprop, the paper's losses) on groups of 3 views; resumable: the state\n"
                        "OUT.state is saved every --checkpoint_minutes, at the end and on SIGINT/SIGTERM, and a rerun of\n"
                        "the same command continues from it. See docs/training/README.md.",
                        options, vm)) {
    return 0;
  }
  {
    char x = 0;
    std::istringstream in(crop);
    in >> d.crop_width >> x >> d.crop_height;
    MVS2_CHECK(!in.fail() && x == 'x' && in.peek() == EOF, "train: --crop must be WxH, got '" << crop << "'");
  }
  MVS2_CHECK(iters > 0, "train: --iters must be positive, got " << iters);
  MVS2_CHECK(log_every > 0 && validate_every > 0, "train: --log_every and --validate_every must be positive");
  MVS2_CHECK(checkpoint_minutes > 0.0, "train: --checkpoint_minutes must be positive, got " << checkpoint_minutes);
  t.loss = network::LossOptions::Ablation(loss_name);
  if (vm.count("use_unary")) t.loss.use_unary = vm["use_unary"].as<bool>();
  if (vm.count("use_smoothness")) t.loss.use_smoothness = vm["use_smoothness"].as<bool>();
  if (vm.count("use_image_consistency")) t.loss.use_image_consistency = vm["use_image_consistency"].as<bool>();
  if (vm.count("use_depth_consistency")) t.loss.use_depth_consistency = vm["use_depth_consistency"].as<bool>();
  if (vm.count("use_brightness_consistency")) {
    t.loss.use_brightness_consistency = vm["use_brightness_consistency"].as<bool>();
  }
  if (vm.count("smoothness_weight")) t.loss.smoothness_weight = vm["smoothness_weight"].as<double>();
  t.loss.Check();
  d.seed = seed;
  d.num_views = t.network.num_views;
  t.seed = seed;
  t.device = device;
  t.num_threads = threads;
  network::CheckTrainingSize(t.network, d.crop_width, d.crop_height);

  const std::string name = fs::path(out).stem().string();
  const std::string state_path = out + ".state";
  if (report_path.empty()) report_path = "docs/training/" + name + ".md";
  if (fs::path(out).has_parent_path()) CreateDirectories(fs::path(out).parent_path().string());
  std::string command_line = "mvs2";
  for (int i = 0; i < argc; ++i) command_line += std::string(" ") + argv[i];

  Logger log(log_path);
  std::ostringstream data_log;
  const auto load_start = std::chrono::steady_clock::now();
  train::TrainDataOptions train_options = d;
  train_options.load_ground_truth = false;
  train::TrainData data(workspaces, train_options, &data_log);
  std::unique_ptr<train::TrainData> val_data;
  std::vector<network::TrainingGroup> val;
  if (!val_workspaces.empty()) {
    val_data = std::make_unique<train::TrainData>(val_workspaces, d, &data_log);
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

  train::TrainingReport report;
  report.name = name;
  report.command_line = command_line;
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
    train::WriteTrainingReport(report_path, report);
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

}  // namespace

MVS2_COMMAND(kTrainCommand.name, kTrainCommand.summary, RunTrain);

}  // namespace cli
}  // namespace mvs2
