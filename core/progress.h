// Progress of a long loop: "[i/N] what item ... elapsed 12.3 s, eta 40.1 s".
//
// On a terminal every step prints a line; when stdout is not a terminal (logs, CI) a line is printed at most
// every `quiet_interval_s` seconds, plus the first and last steps, so logs stay short but never go silent.
// Step() is thread-safe, so pool workers may report directly.
#pragma once

#include <chrono>
#include <cstddef>
#include <iosfwd>
#include <mutex>
#include <string>

namespace mvs2 {

struct ProgressOptions {
  // Where lines go; nullptr means std::cout.
  std::ostream* stream = nullptr;
  // -1: detect whether stdout is a terminal; 0: not a terminal; 1: a terminal.
  int terminal = -1;
  // Seconds between lines when not on a terminal.
  double quiet_interval_s = 5.0;
};

class Progress {
 public:
  Progress(std::string what, size_t total, ProgressOptions options = {});

  // Marks `count` more steps done; `item` (e.g. an image name) is shown on the line.
  void Step(const std::string& item = "", size_t count = 1);
  // Prints a final "done" line with the total time, once.
  void Finish();

  size_t done() const;
  double ElapsedSeconds() const;

  // "12.3 s", "4 min 05 s", "1 h 02 min".
  static std::string FormatDuration(double seconds);

 private:
  void PrintLine(const std::string& item);

  std::string what_;
  size_t total_;
  ProgressOptions options_;
  bool terminal_;
  std::chrono::steady_clock::time_point start_;
  std::chrono::steady_clock::time_point last_print_;
  size_t done_ = 0;
  bool finished_ = false;
  mutable std::mutex mutex_;
};

}  // namespace mvs2
