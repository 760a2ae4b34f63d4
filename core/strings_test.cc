#include "core/strings.h"

#include "core/error.h"

#include <gtest/gtest.h>

namespace mvs2 {
namespace {

TEST(Strings, JoinWithAndWithoutALimit) {
  EXPECT_EQ(JoinStrings({}, ", "), "");
  EXPECT_EQ(JoinStrings({"a"}, ", "), "a");
  EXPECT_EQ(JoinStrings({"a", "b", "c"}, ", "), "a, b, c");
  EXPECT_EQ(JoinStrings({"a", "b", "c"}, ", ", 3), "a, b, c");
  EXPECT_EQ(JoinStrings({"a", "b", "c", "d"}, "; ", 2), "a; b; and 2 more");
}

TEST(Strings, SplitKeepsInnerEmptyPiecesButNoTrailingOne) {
  EXPECT_TRUE(SplitString("", '\t').empty());
  EXPECT_EQ(SplitString("a\tb", '\t'), (std::vector<std::string>{"a", "b"}));
  EXPECT_EQ(SplitString("a,,b", ','), (std::vector<std::string>{"a", "", "b"}));
  EXPECT_EQ(SplitString("a,b,", ','), (std::vector<std::string>{"a", "b"}));
  EXPECT_EQ(SplitString(JoinStrings({"x y", "z"}, "\t"), '\t'), (std::vector<std::string>{"x y", "z"}));
}

TEST(Strings, ShellWordsHonourQuotesAndBackslashes) {
  using Words = std::vector<std::string>;
  EXPECT_EQ(SplitShellWords("", "--x"), Words());
  EXPECT_EQ(SplitShellWords("  \t ", "--x"), Words());
  EXPECT_EQ(SplitShellWords("--mem=8G  --time=2:00:00 ", "--x"), (Words{"--mem=8G", "--time=2:00:00"}));
  EXPECT_EQ(SplitShellWords("--comment='two  words' -J x", "--x"), (Words{"--comment=two  words", "-J", "x"}));
  EXPECT_EQ(SplitShellWords("--comment=\"a \\\"b\\\" \\$c \\d\"", "--x"), (Words{"--comment=a \"b\" $c \\d"}));
  EXPECT_EQ(SplitShellWords("a\\ b c\\'d", "--x"), (Words{"a b", "c'd"}));
  EXPECT_EQ(SplitShellWords("'' \"\" x''y", "--x"), (Words{"", "", "xy"}));
  EXPECT_EQ(SplitShellWords("'it'\\''s'", "--x"), (Words{"it's"}));
  EXPECT_EQ(SplitShellWords("'a\\b' \"$x\"", "--x"), (Words{"a\\b", "$x"}));
  for (const std::string bad : {"--comment='a b", "--comment=\"a b", "a\\", "'x'\"y"}) {
    try {
      SplitShellWords(bad, "--slurm_args");
      ADD_FAILURE() << "no error for " << bad;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("--slurm_args: "), std::string::npos) << e.what();
      EXPECT_EQ(std::string(e.what()).find('\n'), std::string::npos) << e.what();
    }
  }
  try {
    SplitShellWords("--mem=8G --comment='a b", "--slurm_args");
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("--slurm_args: unterminated single quote at character 20 of: --mem=8G"),
              std::string::npos)
        << e.what();
  }
}

TEST(Strings, WholeIntsAndPairsOfThem) {
  EXPECT_EQ(ParseInt("42"), 42);
  EXPECT_EQ(ParseInt("-1"), -1);
  EXPECT_EQ(ParseInt(""), std::nullopt);
  EXPECT_EQ(ParseInt("4x"), std::nullopt);
  EXPECT_EQ(ParseInt("x"), std::nullopt);
  EXPECT_EQ(ParseInt("99999999999"), std::nullopt);
  EXPECT_EQ(ParseIntPair("3:7", ':'), std::make_pair(3, 7));
  EXPECT_EQ(ParseIntPair("2/5", '/'), std::make_pair(2, 5));
  EXPECT_EQ(ParseIntPair("2/5", ':'), std::nullopt);
  EXPECT_EQ(ParseIntPair(":5", ':'), std::nullopt);
  EXPECT_EQ(ParseIntPair("3:", ':'), std::nullopt);
  EXPECT_EQ(ParseIntPair("3:5:7", ':'), std::nullopt);
}

TEST(Strings, ExactNumbersReadBackBitForBit) {
  for (const double value : {0.1, 1.0 / 3.0, 2.5, 1e-300, 123456789.123456789, -0.0}) {
    EXPECT_EQ(std::stod(FormatExact(value)), value) << FormatExact(value);
  }
  EXPECT_EQ(FormatExact(0.1), "0.10000000000000001");
  EXPECT_EQ(FormatExact(3), "3");
}

TEST(Strings, FirstLineStopsAtTheFirstNewline) {
  EXPECT_EQ(FirstLine("colmap mapper failed\nlog tail\nmore"), "colmap mapper failed");
  EXPECT_EQ(FirstLine("one line"), "one line");
  EXPECT_EQ(FirstLine(""), "");
}

TEST(Strings, Base64MatchesRfc4648) {
  EXPECT_EQ(Base64(""), "");
  EXPECT_EQ(Base64("f"), "Zg==");
  EXPECT_EQ(Base64("fo"), "Zm8=");
  EXPECT_EQ(Base64("foo"), "Zm9v");
  EXPECT_EQ(Base64("foobar"), "Zm9vYmFy");
  EXPECT_EQ(Base64(std::string("\xff\x00\x80", 3)), "/wCA");
}

}  // namespace
}  // namespace mvs2
