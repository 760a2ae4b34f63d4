// The training report of `mvs2 train`: a Markdown page (command line, data, time, iterations, final losses,
// validation table) with PNG plots of the loss and validation curves drawn with OpenCV. Rewritten at every
// checkpoint, so an interrupted run still has an up-to-date report.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "network/training.h"
#include "pipelines/training/train_data.h"

namespace mvs2 {
namespace train {

struct PlotSeries {
  std::string name;
  std::vector<double> x, y;
};

// A line plot with axes, ticks, axis labels, a title and a legend (one colour per series). log_y plots
// log10(y) with labels in y's units; non-positive values are left out then. Written atomically as PNG.
void DrawLinePlot(const std::string& path, const std::string& title, const std::string& x_label,
                  const std::string& y_label, const std::vector<PlotSeries>& series, bool log_y);

// Running mean over `window` points (centred; shorter at the ends), for noisy per-iteration losses.
std::vector<double> Smoothed(const std::vector<double>& values, int window);

struct TrainingReport {
  std::string name;          // model name, e.g. "mvs2_default"
  std::vector<std::string> command_line;  // argv, "mvs2" first
  std::string status;        // "running", "finished", "interrupted (SIGTERM)", ...
  std::string started_utc;
  std::string updated_utc;
  double elapsed_seconds = 0.0;   // training time of this and earlier (resumed) sessions
  int64_t iterations = 0;
  int64_t target_iterations = 0;
  std::string checkpoint_path;    // the exported network/checkpoint.h file
  std::string state_path;
  std::string trainer_options;    // TrainerOptions::ToText()
  std::string data_options;       // a line per TrainDataOptions field
  std::vector<WorkspaceSummary> training_data;
  std::vector<WorkspaceSummary> validation_data;
  std::vector<std::string> notes;  // credits, licences
  std::vector<network::LossRecord> losses;
  std::vector<network::ValidationResult> validation;
};

// Writes `markdown_path` and, beside it, NAME_loss.png and (with validation results) NAME_validation.png,
// where NAME is the Markdown file's stem. Creates the folder. Absolute paths (checkpoint, state, workspaces,
// the command line's arguments) are written relative to the working directory, the project root when the
// recipe trains (scripts/train_default.sh), so that a committed report names no folder of one machine.
void WriteTrainingReport(const std::string& markdown_path, const TrainingReport& report);

}  // namespace train
}  // namespace mvs2
