#include "tests/test_util.h"

#include <unistd.h>

#include <sys/wait.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>

#include <gtest/gtest.h>

#include "core/file_io.h"

namespace fs = std::filesystem;

namespace mvs2 {
namespace test {

std::mt19937& Rng() {
  static std::mt19937 rng(2024);
  return rng;
}

double Uniform(double lo, double hi) { return std::uniform_real_distribution<double>(lo, hi)(Rng()); }

TempDir::TempDir() {
  const ::testing::TestInfo* info = ::testing::UnitTest::GetInstance()->current_test_info();
  std::string name = info != nullptr ? std::string(info->test_suite_name()) + "." + info->name() : "mvs2";
  for (char& c : name) {
    if (c == '/') c = '_';
  }
  path_ = CreateTemporaryDirectory(name);
}

TempDir::~TempDir() {
  if (std::getenv("MVS2_KEEP_TEST_DIRS") != nullptr) return;
  std::error_code ec;
  fs::remove_all(path_, ec);
}

std::string SourceDir() {
  if (const char* env = std::getenv("MVS2_SOURCE_DIR")) return env;
  return fs::current_path().string();
}

std::string SharedDataDir() {
  if (const char* env = std::getenv("MVS2_SHARED_DATA")) return fs::is_directory(env) ? env : "";
  const fs::path candidate = fs::path(SourceDir()) / ".." / "shared" / "data";
  return fs::is_directory(candidate) ? fs::canonical(candidate).string() : "";
}

}  // namespace test
}  // namespace mvs2

namespace mvs2 {
namespace test {

CommandResult RunCommand(const std::string& command_line) {
  CommandResult result;
  FILE* pipe = ::popen((command_line + " 2>&1").c_str(), "r");
  if (pipe == nullptr) throw std::runtime_error("cannot run: " + command_line);
  char buffer[4096];
  size_t n;
  while ((n = std::fread(buffer, 1, sizeof(buffer), pipe)) > 0) result.output.append(buffer, n);
  const int status = ::pclose(pipe);
  result.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  return result;
}

std::string BuildPath(const std::string& relative) {
  const char* env = std::getenv("MVS2_BUILD_DIR");
  const fs::path build = env != nullptr ? fs::path(env) : fs::path(SourceDir()) / "build";
  return (build / relative).string();
}

}  // namespace test
}  // namespace mvs2
