#include "core/error.h"

#include <gtest/gtest.h>

namespace mvs2 {
namespace {

std::string MessageOf(const std::function<void()>& fn) {
  try {
    fn();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(Check, PassingChecksDoNotThrow) {
  EXPECT_NO_THROW(MVS2_CHECK(1 + 1 == 2, "never"));
  EXPECT_NO_THROW(MVS2_CHECK_LE(3, 3, "never"));
}

TEST(Check, MessageNamesSourceLocationEntityAndValue) {
  const std::string path = "scene/cameras.bin";
  const int width = -3;
  const std::string message = MessageOf([&] { MVS2_CHECK(width > 0, path << ": camera 7 has width " << width); });
  EXPECT_EQ(message.rfind("core/error_test.cc:", 0), 0u) << message;
  EXPECT_NE(message.find("scene/cameras.bin: camera 7 has width -3"), std::string::npos) << message;
  EXPECT_NE(message.find("[check failed: width > 0]"), std::string::npos) << message;
}

TEST(Check, ComparisonsPrintBothValues) {
  const size_t expected = 4, got = 3;
  const std::string message = MessageOf([&] { MVS2_CHECK_EQ(got, expected, "images.bin: point count"); });
  EXPECT_NE(message.find("images.bin: point count (got = 3, expected = 4)"), std::string::npos) << message;
  EXPECT_NE(message.find("[check failed: got == expected]"), std::string::npos) << message;
}

TEST(Check, ThrowHasNoConditionAndEvaluatesOnce) {
  int calls = 0;
  auto count = [&] { return ++calls; };
  MessageOf([&] { MVS2_CHECK_GT(count(), 5, "x"); });
  EXPECT_EQ(calls, 1);
  const std::string message = MessageOf([] { MVS2_THROW("model " << 42 << " is broken"); });
  EXPECT_NE(message.find(": model 42 is broken"), std::string::npos);
  EXPECT_EQ(message.find("check failed"), std::string::npos);
}

}  // namespace
}  // namespace mvs2
