// `mvs2 train`: the command line of train::RunTraining (pipelines/training/train.h; docs/training/README.md).
#include <sstream>
#include <string>
#include <vector>

#include <boost/program_options.hpp>

#include "core/error.h"
#include "core/startup.h"
#include "network/training.h"
#include "pipelines/commands/command.h"
#include "pipelines/commands/network_commands.h"
#include "pipelines/training/train.h"

namespace po = boost::program_options;

namespace mvs2 {
namespace cli {
namespace {

int RunTrain(int argc, char** argv) {
  InitProcess();
  train::TrainRunOptions run;
  std::string crop = "160x128", device = "cpu", loss_name = "full";
  int threads = -1;
  uint64_t seed = 1;
  network::TrainerOptions& t = run.trainer;
  t.network.num_depths = 48;
  train::TrainDataOptions& d = run.data;
  po::options_description options("Options");
  // clang-format off
  options.add_options()
      ("workspace", po::value<std::vector<std::string>>(&run.workspaces)->required(),
       "training workspace (images/ + sparse/); repeat for several")
      ("val_workspace", po::value<std::vector<std::string>>(&run.val_workspaces),
       "validation workspace with gt/depth (mvs2 synth output); repeat for several")
      ("out", po::value<std::string>(&run.out)->required(), "the checkpoint to write, e.g. models/NAME.pt")
      ("iters", po::value<int64_t>(&run.iters)->default_value(run.iters), "total iterations (one group each)")
      ("resume", po::value<std::string>(&run.resume), "trainer state to resume (default: OUT.state when it exists)")
      ("crop", po::value<std::string>(&crop)->default_value(crop), "training crop WxH (multiples of 4)")
      ("num_depths", po::value<int>(&t.network.num_depths)->default_value(t.network.num_depths), "depth planes D")
      ("checkpoint_minutes", po::value<double>(&run.checkpoint_minutes)->default_value(run.checkpoint_minutes),
       "save state, checkpoint and report every M minutes")
      ("threads", po::value<int>(&threads)->default_value(threads), "LibTorch threads, -1 = all cores")
      ("device", po::value<std::string>(&device)->default_value(device), "cpu, cuda or cuda:K")
      ("seed", po::value<uint64_t>(&seed)->default_value(seed), "seed of the weights and of the data sampling")
      ("log", po::value<std::string>(&run.log_path), "also append the log lines to this file")
      ("report", po::value<std::string>(&run.report_path), "training report (default docs/training/NAME.md)")
      ("log_every", po::value<int>(&run.log_every)->default_value(run.log_every), "log the losses every N iterations")
      ("validate_every", po::value<int>(&run.validate_every)->default_value(run.validate_every),
       "validate every N iterations (with --val_workspace)")
      ("val_groups", po::value<int>(&run.val_groups)->default_value(run.val_groups), "validation groups per val workspace")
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
      ("lr_decay_every", po::value<int64_t>(&run.lr_decay_every)->default_value(0),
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
  t.loss = network::LossOptions::Ablation(loss_name);
  if (vm.count("use_unary")) t.loss.use_unary = vm["use_unary"].as<bool>();
  if (vm.count("use_smoothness")) t.loss.use_smoothness = vm["use_smoothness"].as<bool>();
  if (vm.count("use_image_consistency")) t.loss.use_image_consistency = vm["use_image_consistency"].as<bool>();
  if (vm.count("use_depth_consistency")) t.loss.use_depth_consistency = vm["use_depth_consistency"].as<bool>();
  if (vm.count("use_brightness_consistency")) {
    t.loss.use_brightness_consistency = vm["use_brightness_consistency"].as<bool>();
  }
  if (vm.count("smoothness_weight")) t.loss.smoothness_weight = vm["smoothness_weight"].as<double>();
  d.seed = seed;
  d.num_views = t.network.num_views;
  t.seed = seed;
  t.device = device;
  t.num_threads = threads;
  run.command_line = {"mvs2"};
  for (int i = 0; i < argc; ++i) run.command_line.push_back(argv[i]);
  return train::RunTraining(run);
}

}  // namespace

MVS2_COMMAND(kTrainCommand.name, kTrainCommand.summary, RunTrain);

}  // namespace cli
}  // namespace mvs2
