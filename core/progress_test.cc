#include "core/progress.h"

#include <sstream>
#include <thread>

#include <gtest/gtest.h>

#include "core/thread_pool.h"

namespace mvs2 {
namespace {

size_t CountLines(const std::string& text) { return std::count(text.begin(), text.end(), '\n'); }

TEST(Progress, TerminalPrintsEveryStepWithEta) {
  std::ostringstream out;
  Progress progress("depth maps", 3, {&out, 1, 5.0});
  progress.Step("0001.png");
  progress.Step("0002.png");
  progress.Step("0003.png");
  const std::string text = out.str();
  EXPECT_EQ(CountLines(text), 3u);
  EXPECT_NE(text.find("[1/3] depth maps 0001.png ... elapsed "), std::string::npos) << text;
  EXPECT_NE(text.find(", eta "), std::string::npos) << text;
  EXPECT_NE(text.find("[3/3] depth maps 0003.png"), std::string::npos) << text;
  progress.Finish();
  progress.Finish();
  EXPECT_EQ(CountLines(out.str()), 4u);
  EXPECT_NE(out.str().find("depth maps: 3/3 done in "), std::string::npos);
}

TEST(Progress, NotATerminalIsQuietBetweenIntervals) {
  std::ostringstream out;
  Progress progress("fusion", 1000, {&out, 0, 3600.0});
  for (int i = 0; i < 1000; ++i) progress.Step();
  // First and last steps only: the interval never elapsed.
  EXPECT_EQ(CountLines(out.str()), 2u) << out.str();
  EXPECT_NE(out.str().find("[1000/1000] fusion"), std::string::npos);
}

TEST(Progress, NotATerminalStillPrintsEveryInterval) {
  std::ostringstream out;
  Progress progress("training", 4, {&out, 0, 0.05});
  progress.Step();
  std::this_thread::sleep_for(std::chrono::milliseconds(80));
  progress.Step();  // interval elapsed: printed
  progress.Step();  // too soon: quiet
  progress.Step();  // last: printed
  EXPECT_EQ(CountLines(out.str()), 3u) << out.str();
}

TEST(Progress, ThreadSafeCounting) {
  std::ostringstream out;
  Progress progress("views", 500, {&out, 0, 3600.0});
  ParallelFor(500, 4, [&](size_t, int) { progress.Step(); });
  EXPECT_EQ(progress.done(), 500u);
}

TEST(Progress, FormatDuration) {
  EXPECT_EQ(Progress::FormatDuration(3.14), "3.1 s");
  EXPECT_EQ(Progress::FormatDuration(0.314), "0.31 s");
  EXPECT_EQ(Progress::FormatDuration(245), "4 min 05 s");
  EXPECT_EQ(Progress::FormatDuration(3720), "1 h 02 min");
}

}  // namespace
}  // namespace mvs2
