// `mvs2 train` as a typed function: unsupervised training of the MVS2 network on COLMAP workspaces, resumable
// (OUT.state), with a log and the training report rewritten at every checkpoint (docs/training/README.md).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "network/training.h"
#include "pipelines/training/train_data.h"

namespace mvs2 {
namespace train {

struct TrainRunOptions {
  std::vector<std::string> workspaces;      // training workspaces (images/ + sparse/)
  std::vector<std::string> val_workspaces;  // validation workspaces with gt/depth (mvs2 synth output)
  std::string out;                          // the checkpoint to write; the state is OUT.state
  std::string resume;                       // trainer state to resume; empty = OUT.state when it exists
  std::string log_path;                     // also append the log lines here; empty = stdout only
  std::string report_path;                  // empty = docs/training/NAME.md
  int64_t iters = 100000;                   // total iterations, one group each
  double checkpoint_minutes = 10.0;         // state, checkpoint and report every M minutes
  int log_every = 10;
  int validate_every = 500;
  int val_groups = 8;                       // validation groups per validation workspace
  int64_t lr_decay_every = 0;               // 0 = 2 epochs (2 x reference views), as in the paper
  network::TrainerOptions trainer;          // the maths, the seed, the device and the threads
  TrainDataOptions data;
  std::vector<std::string> command_line;    // for the report: argv, "mvs2" first

  // Throws naming the bad field and value.
  void Check() const;
};

// Trains until `iters` or SIGINT/SIGTERM (handlers installed here), saving state, checkpoint and report at the
// end too. Returns the exit code: 0 when finished, 128 + the signal when stopped (the state is saved and the
// same call resumes).
int RunTraining(TrainRunOptions options);

}  // namespace train
}  // namespace mvs2
