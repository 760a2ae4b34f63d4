// Every input the fuzzers once crashed on (tests/fuzz/regressions/TARGET/*) goes through the same entry point
// as in the fuzzer and must end in success or a clean mvs2::Error, and every seed the writers make must be
// read back without an error, so that the fuzzers start from valid files.
#include <filesystem>
#include <set>
#include <string>

#include <gtest/gtest.h>

#include "core/error.h"
#include "core/file_io.h"
#include "tests/fuzz/targets.h"
#include "tests/test_util.h"

namespace fs = std::filesystem;

namespace mvs2 {
namespace {

fs::path RegressionDir() { return fs::path(test::SourceDir()) / "tests" / "fuzz" / "regressions"; }

TEST(FuzzRegression, EveryCommittedInputEndsInSuccessOrAnError) {
  int inputs = 0;
  for (const fuzz::Target& target : fuzz::Targets()) {
    const fs::path dir = RegressionDir() / target.name;
    if (!fs::is_directory(dir)) continue;
    for (const std::string& name : ListFilesRecursive(dir.string())) {
      const std::string path = (dir / name).string();
      SCOPED_TRACE(path);
      ++inputs;
      const std::string bytes = ReadFile(path);
      EXPECT_LE(bytes.size(), target.max_len) << "a regression input the fuzzer could not have made";
      try {
        target.run(bytes);
      } catch (const Error&) {
        // rejected with a message: fine
      } catch (const std::exception& e) {
        ADD_FAILURE() << "not an mvs2::Error: " << typeid(e).name() << ": " << e.what();
      }
    }
  }
  RecordProperty("inputs", inputs);
}

TEST(FuzzRegression, EveryFolderNamesATarget) {
  if (!fs::is_directory(RegressionDir())) GTEST_SKIP() << "no regression inputs yet";
  std::set<std::string> names;
  for (const fuzz::Target& target : fuzz::Targets()) names.insert(target.name);
  for (const auto& entry : fs::directory_iterator(RegressionDir())) {
    if (entry.is_directory()) {
      EXPECT_TRUE(names.count(entry.path().filename().string())) << entry.path();
    }
  }
}

TEST(FuzzSeeds, TheWritersSeedsAreReadBackWithoutErrors) {
  for (const fuzz::Target& target : fuzz::Targets()) {
    const std::vector<fuzz::Seed> seeds = fuzz::MakeSeeds(target.name);
    EXPECT_FALSE(seeds.empty()) << target.name;
    for (const fuzz::Seed& seed : seeds) {
      EXPECT_LE(seed.bytes.size(), target.max_len) << target.name << "/" << seed.name;
      try {
        target.run(seed.bytes);
      } catch (const std::exception& e) {
        ADD_FAILURE() << target.name << "/" << seed.name << ": " << e.what();
      }
    }
  }
}

}  // namespace
}  // namespace mvs2
