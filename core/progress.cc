#include "core/progress.h"

#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <iostream>
#include <sstream>

namespace mvs2 {

Progress::Progress(std::string what, size_t total, ProgressOptions options)
    : what_(std::move(what)), total_(total), options_(options) {
  if (options_.stream == nullptr) options_.stream = &std::cout;
  terminal_ = options_.terminal < 0 ? isatty(fileno(stdout)) != 0 : options_.terminal > 0;
  start_ = std::chrono::steady_clock::now();
  last_print_ = start_;
}

size_t Progress::done() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return done_;
}

double Progress::ElapsedSeconds() const {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
}

std::string Progress::FormatDuration(double seconds) {
  char buffer[64];
  if (seconds < 1) {
    std::snprintf(buffer, sizeof(buffer), "%.2f s", seconds);  // short steps: one decimal would say little
  } else if (seconds < 60) {
    std::snprintf(buffer, sizeof(buffer), "%.1f s", seconds);
  } else if (seconds < 3600) {
    const long s = std::lround(seconds);
    std::snprintf(buffer, sizeof(buffer), "%ld min %02ld s", s / 60, s % 60);
  } else {
    const long m = std::lround(seconds / 60);
    std::snprintf(buffer, sizeof(buffer), "%ld h %02ld min", m / 60, m % 60);
  }
  return buffer;
}

void Progress::Step(const std::string& item, size_t count) {
  std::lock_guard<std::mutex> lock(mutex_);
  done_ += count;
  const auto now = std::chrono::steady_clock::now();
  const double since_print = std::chrono::duration<double>(now - last_print_).count();
  const bool first_or_last = done_ == count || done_ >= total_;
  if (terminal_ || first_or_last || since_print >= options_.quiet_interval_s) {
    last_print_ = now;
    PrintLine(item);
  }
}

void Progress::PrintLine(const std::string& item) {
  const double elapsed = ElapsedSeconds();
  std::ostringstream line;
  line << "[" << done_ << "/" << total_ << "] " << what_;
  if (!item.empty()) line << " " << item;
  line << " ... elapsed " << FormatDuration(elapsed);
  if (done_ > 0 && done_ < total_) {
    line << ", eta " << FormatDuration(elapsed / done_ * (total_ - done_));
  }
  *options_.stream << line.str() << std::endl;
}

void Progress::Finish() {
  std::lock_guard<std::mutex> lock(mutex_);
  if (finished_) return;
  finished_ = true;
  *options_.stream << what_ << ": " << done_ << "/" << total_ << " done in " << FormatDuration(ElapsedSeconds())
                   << std::endl;
}

}  // namespace mvs2
