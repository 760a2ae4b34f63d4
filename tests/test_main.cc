// Shared GoogleTest main: every test starts from the same random seed (MVS2_TEST_SEED, default 2024), so a
// failure reproduces whatever order or subset of tests runs.
#include <cstdlib>
#include <iostream>

#include <gtest/gtest.h>

#include "core/startup.h"
#include "tests/test_util.h"

namespace {

class SeedListener : public ::testing::EmptyTestEventListener {
 public:
  explicit SeedListener(unsigned seed) : seed_(seed) {}
  void OnTestStart(const ::testing::TestInfo&) override { mvs2::test::Rng().seed(seed_); }

 private:
  unsigned seed_;
};

}  // namespace

int main(int argc, char** argv) {
  mvs2::InitProcess();
  ::testing::InitGoogleTest(&argc, argv);
  unsigned seed = 2024;
  if (const char* env = std::getenv("MVS2_TEST_SEED")) seed = static_cast<unsigned>(std::strtoul(env, nullptr, 10));
  ::testing::UnitTest::GetInstance()->listeners().Append(new SeedListener(seed));
  return RUN_ALL_TESTS();
}
