// Helpers shared by all tests: the seeded random generator, temporary folders and paths to shared data.
#pragma once

#include <random>
#include <string>

namespace mvs2 {
namespace test {

// Reseeded before every test by the shared main.
std::mt19937& Rng();
// Uniform double in [lo, hi) from Rng().
double Uniform(double lo, double hi);

// A fresh folder under the system temp dir, removed when the object dies (kept when MVS2_KEEP_TEST_DIRS is set).
class TempDir {
 public:
  TempDir();
  ~TempDir();
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  const std::string& path() const { return path_; }
  std::string operator/(const std::string& name) const { return path_ + "/" + name; }

 private:
  std::string path_;
};

// ../shared/data seen from the project root (or MVS2_SHARED_DATA); empty when absent. Tests that need it call
// GTEST_SKIP() with a message when it is empty.
std::string SharedDataDir();

// The project root (MVS2_SOURCE_DIR, set by CTest), for committed test inputs.
std::string SourceDir();

}  // namespace test
}  // namespace mvs2

namespace mvs2 {
namespace test {

struct CommandResult {
  int exit_code = -1;
  std::string output;  // stdout and stderr together
};
// Runs a shell command line (through /bin/sh), capturing its output.
CommandResult RunCommand(const std::string& command_line);
// Path of a built executable, e.g. BuildPath("pipelines/mvs2").
std::string BuildPath(const std::string& relative);

}  // namespace test
}  // namespace mvs2
