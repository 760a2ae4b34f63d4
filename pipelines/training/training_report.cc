#include "pipelines/training/training_report.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iomanip>
#include <limits>
#include <map>
#include <sstream>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.h"
#include "core/file_io.h"

namespace fs = std::filesystem;

namespace mvs2 {
namespace train {
namespace {

const cv::Scalar kPalette[] = {{40, 40, 40},   {200, 90, 30},  {40, 150, 40},  {30, 30, 210}, {170, 60, 170},
                               {20, 160, 200}, {140, 110, 60}, {90, 90, 250},  {0, 200, 120}, {160, 160, 0}};

std::string Number(double value) {
  std::ostringstream out;
  out << std::setprecision(3) << value;
  return out.str();
}

std::string Fixed(double value, int digits) {
  std::ostringstream out;
  out << std::fixed << std::setprecision(digits) << value;
  return out.str();
}

// A path as the report shows it: relative to the working directory when absolute (core/file_io.h).
std::string Shown(const std::string& path) { return PathRelativeTo(path, "."); }

// The command line with every absolute path argument (also as --option=PATH) written relative.
std::string ShownCommandLine(const std::vector<std::string>& args) {
  std::string line;
  for (const std::string& arg : args) {
    const size_t eq = arg.rfind("--", 0) == 0 ? arg.find('=') : std::string::npos;
    const std::string shown = eq == std::string::npos ? Shown(arg) : arg.substr(0, eq + 1) + Shown(arg.substr(eq + 1));
    line += (line.empty() ? "" : " ") + shown;
  }
  return line;
}

std::string Duration(double seconds) {
  const int64_t s = static_cast<int64_t>(seconds);
  std::ostringstream out;
  out << s / 3600 << " h " << std::setw(2) << std::setfill('0') << (s / 60) % 60 << " min";
  return out.str();
}

// Tick values covering [lo, hi]: steps of 1, 2 or 5 times a power of ten.
std::vector<double> Ticks(double lo, double hi, int target) {
  const double span = hi - lo;
  if (!(span > 0)) return {lo};
  const double raw = span / target;
  const double power = std::pow(10.0, std::floor(std::log10(raw)));
  double step = power;
  for (double m : {1.0, 2.0, 5.0, 10.0}) {
    step = m * power;
    if (step >= raw) break;
  }
  std::vector<double> ticks;
  for (double t = std::ceil(lo / step) * step; t <= hi + 1e-9 * span; t += step) ticks.push_back(t);
  return ticks;
}

}  // namespace

std::vector<double> Smoothed(const std::vector<double>& values, int window) {
  std::vector<double> out(values.size());
  const int half = std::max(0, window / 2);
  std::vector<double> prefix(values.size() + 1, 0.0);
  for (size_t i = 0; i < values.size(); ++i) prefix[i + 1] = prefix[i] + values[i];
  for (size_t i = 0; i < values.size(); ++i) {
    const size_t lo = i >= static_cast<size_t>(half) ? i - half : 0;
    const size_t hi = std::min(values.size(), i + half + 1);
    out[i] = (prefix[hi] - prefix[lo]) / static_cast<double>(hi - lo);
  }
  return out;
}

void DrawLinePlot(const std::string& path, const std::string& title, const std::string& x_label,
                  const std::string& y_label, const std::vector<PlotSeries>& series, bool log_y) {
  const int width = 960, height = 540;
  const int left = 90, right = 235, top = 50, bottom = 70;
  cv::Mat canvas(height, width, CV_8UC3, cv::Scalar(255, 255, 255));
  auto transform_y = [log_y](double y) { return log_y ? std::log10(y) : y; };
  double x_lo = std::numeric_limits<double>::infinity(), x_hi = -x_lo, y_lo = x_lo, y_hi = -x_lo;
  for (const PlotSeries& s : series) {
    for (size_t i = 0; i < s.x.size() && i < s.y.size(); ++i) {
      if (!std::isfinite(s.y[i]) || (log_y && s.y[i] <= 0)) continue;
      x_lo = std::min(x_lo, s.x[i]);
      x_hi = std::max(x_hi, s.x[i]);
      y_lo = std::min(y_lo, transform_y(s.y[i]));
      y_hi = std::max(y_hi, transform_y(s.y[i]));
    }
  }
  const bool has_data = std::isfinite(x_lo) && std::isfinite(y_lo);
  if (!has_data) x_lo = 0, x_hi = 1, y_lo = 0, y_hi = 1;
  if (x_hi <= x_lo) x_hi = x_lo + 1;
  if (y_hi <= y_lo) {
    const double pad = std::max(1e-6, std::abs(y_lo) * 0.05);
    y_lo -= pad;
    y_hi += pad;
  }
  const double y_pad = 0.05 * (y_hi - y_lo);
  y_lo -= y_pad;
  y_hi += y_pad;
  const int plot_w = width - left - right, plot_h = height - top - bottom;
  auto px = [&](double x) { return left + static_cast<int>(std::lround((x - x_lo) / (x_hi - x_lo) * plot_w)); };
  auto py = [&](double y) { return top + plot_h - static_cast<int>(std::lround((y - y_lo) / (y_hi - y_lo) * plot_h)); };

  const cv::Scalar grid(225, 225, 225), ink(0, 0, 0);
  const int font = cv::FONT_HERSHEY_SIMPLEX;
  for (double t : Ticks(x_lo, x_hi, 6)) {
    cv::line(canvas, {px(t), top}, {px(t), top + plot_h}, grid, 1);
    const std::string label = Number(t);
    cv::putText(canvas, label, {px(t) - 4 * static_cast<int>(label.size()), top + plot_h + 20}, font, 0.45, ink, 1,
                cv::LINE_AA);
  }
  std::vector<double> y_ticks;
  if (log_y) {
    // Decades, and 2x and 5x when the range holds few decades.
    for (double e = std::floor(y_lo); e <= std::ceil(y_hi); e += 1.0) {
      for (double m : {1.0, 2.0, 5.0}) {
        const double t = e + std::log10(m);
        if (t >= y_lo && t <= y_hi && (m == 1.0 || y_hi - y_lo < 3.0)) y_ticks.push_back(t);
      }
    }
    if (y_ticks.size() < 2) y_ticks = Ticks(y_lo, y_hi, 5);
  } else {
    y_ticks = Ticks(y_lo, y_hi, 6);
  }
  for (double t : y_ticks) {
    cv::line(canvas, {left, py(t)}, {left + plot_w, py(t)}, grid, 1);
    const std::string label = Number(log_y ? std::pow(10.0, t) : t);
    cv::putText(canvas, label, {left - 8 - 9 * static_cast<int>(label.size()), py(t) + 5}, font, 0.45, ink, 1,
                cv::LINE_AA);
  }
  cv::rectangle(canvas, {left, top}, {left + plot_w, top + plot_h}, ink, 1);
  cv::putText(canvas, title, {left, top - 18}, font, 0.65, ink, 1, cv::LINE_AA);
  cv::putText(canvas, x_label, {left + plot_w / 2 - 4 * static_cast<int>(x_label.size()), height - 22}, font, 0.5,
              ink, 1, cv::LINE_AA);
  const std::string y_caption = y_label + (log_y ? " (log scale)" : "");
  int baseline = 0;
  const cv::Size caption_size = cv::getTextSize(y_caption, font, 0.5, 1, &baseline);
  cv::Mat y_text(24, caption_size.width + 6, CV_8UC3, cv::Scalar(255, 255, 255));
  cv::putText(y_text, y_caption, {2, 17}, font, 0.5, ink, 1, cv::LINE_AA);
  cv::Mat rotated;
  cv::rotate(y_text, rotated, cv::ROTATE_90_COUNTERCLOCKWISE);
  const int ry = std::max(0, top + plot_h / 2 - rotated.rows / 2);
  if (ry + rotated.rows <= height && rotated.cols + 4 <= left) rotated.copyTo(canvas(cv::Rect(4, ry, rotated.cols, rotated.rows)));

  for (size_t k = 0; k < series.size(); ++k) {
    const cv::Scalar colour = kPalette[k % (sizeof(kPalette) / sizeof(kPalette[0]))];
    const PlotSeries& s = series[k];
    std::vector<cv::Point> points;
    for (size_t i = 0; i < s.x.size() && i < s.y.size(); ++i) {
      if (!std::isfinite(s.y[i]) || (log_y && s.y[i] <= 0)) continue;
      points.emplace_back(px(s.x[i]), py(transform_y(s.y[i])));
    }
    if (points.size() == 1) cv::circle(canvas, points[0], 3, colour, cv::FILLED, cv::LINE_AA);
    if (points.size() > 1) cv::polylines(canvas, points, false, colour, 2, cv::LINE_AA);
    const int ly = top + 10 + 22 * static_cast<int>(k);
    cv::line(canvas, {left + plot_w + 15, ly}, {left + plot_w + 45, ly}, colour, 2, cv::LINE_AA);
    cv::putText(canvas, s.name, {left + plot_w + 52, ly + 5}, font, 0.45, ink, 1, cv::LINE_AA);
  }
  if (!has_data) cv::putText(canvas, "no data yet", {left + plot_w / 2 - 50, top + plot_h / 2}, font, 0.6, ink, 1);
  WriteFileAtomicPath(path, [&](const std::string& tmp) {
    MVS2_CHECK(cv::imwrite(tmp, canvas), "plot " << path << ": OpenCV cannot write " << tmp);
  });
}

void WriteTrainingReport(const std::string& markdown_path, const TrainingReport& report) {
  const fs::path md(markdown_path);
  const std::string folder = md.parent_path().empty() ? std::string(".") : md.parent_path().string();
  CreateDirectories(folder);
  const std::string stem = md.stem().string();
  const std::string loss_png = stem + "_loss.png";
  const std::string val_png = stem + "_validation.png";

  // Loss curves: one line per term, smoothed over about 1% of the run.
  std::vector<std::string> names;
  for (const auto& record : report.losses) {
    for (const auto& term : record.losses) {
      if (std::find(names.begin(), names.end(), term.first) == names.end()) names.push_back(term.first);
    }
  }
  std::vector<PlotSeries> loss_series;
  const int window = std::max(1, static_cast<int>(report.losses.size() / 100));
  for (const std::string& name : names) {
    PlotSeries s;
    s.name = name;
    std::vector<double> raw;
    for (const auto& record : report.losses) {
      for (const auto& term : record.losses) {
        if (term.first != name) continue;
        s.x.push_back(static_cast<double>(record.iteration));
        raw.push_back(term.second);
      }
    }
    s.y = Smoothed(raw, window);
    loss_series.push_back(std::move(s));
  }
  DrawLinePlot(folder + "/" + loss_png, report.name + ": training loss (running mean over " + std::to_string(window) +
                                            " iterations)",
               "iteration", "loss", loss_series, /*log_y=*/true);
  if (!report.validation.empty()) {
    PlotSeries abs_rel{"Abs Rel", {}, {}}, delta{"delta<1.25", {}, {}};
    for (const auto& v : report.validation) {
      abs_rel.x.push_back(static_cast<double>(v.iteration));
      abs_rel.y.push_back(v.abs_rel);
      delta.x.push_back(static_cast<double>(v.iteration));
      delta.y.push_back(v.delta_125);
    }
    DrawLinePlot(folder + "/" + val_png, report.name + ": validation depth error", "iteration", "value",
                 {abs_rel, delta}, /*log_y=*/false);
  }

  std::ostringstream out;
  out << "# Training report: " << report.name << "\n\n";
  out << "| | |\n|---|---|\n";
  out << "| status | " << report.status << " |\n";
  out << "| iterations | " << report.iterations << " of " << report.target_iterations << " |\n";
  out << "| training time | " << Duration(report.elapsed_seconds) << " (" << Fixed(report.elapsed_seconds, 0)
      << " s) |\n";
  if (report.iterations > 0) {
    out << "| time per iteration | " << Fixed(report.elapsed_seconds / static_cast<double>(report.iterations), 2)
        << " s (including data, logging, validation and checkpoints) |\n";
  }
  out << "| started | " << report.started_utc << " |\n";
  out << "| updated | " << report.updated_utc << " |\n";
  out << "| checkpoint | `" << Shown(report.checkpoint_path) << "` |\n";
  out << "| resumable state | `" << Shown(report.state_path) << "` |\n\n";
  out << "Command line:\n\n```\n" << ShownCommandLine(report.command_line) << "\n```\n\n";

  auto data_table = [&out](const std::vector<WorkspaceSummary>& data) {
    out << "| workspace | views | references | cached size | sparse points | depth ranges | neighbours | ground truth |\n";
    out << "|---|---|---|---|---|---|---|---|\n";
    for (const WorkspaceSummary& w : data) {
      out << "| `" << Shown(w.path) << "` | " << w.num_views << " | " << w.num_references << " | " << w.image_width << "x"
          << w.image_height << " | " << w.num_points << " | " << w.depth_range_source << " | " << w.neighbor_source
          << " | " << (w.has_ground_truth ? "yes" : "no") << " |\n";
    }
    out << "\n";
  };
  out << "## Data\n\nTraining:\n\n";
  data_table(report.training_data);
  if (!report.validation_data.empty()) {
    out << "Validation (held out):\n\n";
    data_table(report.validation_data);
  }
  for (const std::string& note : report.notes) out << note << "\n\n";

  out << "## Losses\n\n![loss curves](" << loss_png << ")\n\n";
  if (!report.losses.empty()) {
    // Mean of each term over the last 1% (at least the last 10) iterations.
    const size_t tail = std::min(report.losses.size(), std::max<size_t>(10, report.losses.size() / 100));
    out << "Mean over the last " << tail << " iterations (up to iteration " << report.losses.back().iteration
        << ", learning rate " << Number(report.losses.back().learning_rate) << "):\n\n| term | value |\n|---|---|\n";
    std::map<std::string, std::pair<double, int>> sums;
    for (size_t i = report.losses.size() - tail; i < report.losses.size(); ++i) {
      for (const auto& term : report.losses[i].losses) {
        sums[term.first].first += term.second;
        sums[term.first].second += 1;
      }
    }
    for (const std::string& name : names) {
      if (sums.count(name)) out << "| " << name << " | " << Number(sums[name].first / sums[name].second) << " |\n";
    }
    out << "\n";
  }
  out << "## Validation\n\n";
  if (report.validation.empty()) {
    out << "No validation yet (it needs a --val_workspace with gt/depth).\n\n";
  } else {
    out << "![validation curves](" << val_png << ")\n\n";
    out << "Pooled over every pixel with ground truth; eval mode, no gradients.\n\n";
    out << "| iteration | Abs Rel | delta < 1.25 | pixels | groups | time (s) |\n|---|---|---|---|---|---|\n";
    for (const auto& v : report.validation) {
      out << "| " << v.iteration << " | " << Fixed(v.abs_rel, 4) << " | " << Fixed(v.delta_125, 4) << " | "
          << v.num_pixels << " | " << v.num_groups << " | " << Fixed(v.seconds, 1) << " |\n";
    }
    out << "\n";
  }
  out << "## Options\n\nTrainer (`TrainerOptions::ToText`):\n\n```\n" << report.trainer_options << "```\n\n";
  out << "Data:\n\n```\n" << report.data_options << "```\n";
  WriteTextFileAtomic(markdown_path, out.str());
}

}  // namespace train
}  // namespace mvs2
