#include "network/network_options.h"

#include <gtest/gtest.h>

#include "core/error.h"

namespace mvs2 {
namespace network {
namespace {

TEST(NetworkOptionsTest, DefaultsPassAndTextRoundTrips) {
  NetworkOptions options;
  options.Check();
  options.num_depths = 48;
  options.inverse_depth = true;
  options.spn_iterations = 0;
  options.reference_features = false;
  EXPECT_EQ(NetworkOptions::FromText(options.ToText()), options);
}

TEST(NetworkOptionsTest, CheckpointsWrittenBeforeReferenceFeaturesExistedHadThem) {
  // The committed weights' header has no reference_features line: it reads as the paper's cost volume.
  NetworkOptions variance_only;
  variance_only.reference_features = false;
  std::string text = variance_only.ToText();
  const std::string line = "reference_features=0\n";
  ASSERT_NE(text.find(line), std::string::npos);
  text.erase(text.find(line), line.size());
  EXPECT_TRUE(NetworkOptions::FromText(text).reference_features);
}

TEST(NetworkOptionsTest, BadFieldsAreNamed) {
  NetworkOptions options;
  options.num_depths = 1;
  try {
    options.Check();
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("num_depths"), std::string::npos) << e.what();
  }
  NetworkOptions channels;
  channels.feature_channels = 0;
  EXPECT_THROW(channels.Check(), Error);
  // Upper limits too (checkpoints carry options): each bound is inclusive.
  NetworkOptions wide;
  wide.base_channels = kMaxChannels;
  EXPECT_NO_THROW(wide.Check());
  wide.base_channels = kMaxChannels + 1;
  try {
    wide.Check();
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("base_channels must be in [1, 256], got 257"), std::string::npos) << e.what();
  }
}

TEST(NetworkOptionsTest, FromTextIsStrict) {
  const std::string text = NetworkOptions().ToText();
  EXPECT_THROW(NetworkOptions::FromText(text + "colour=1\n"), Error);
  EXPECT_THROW(NetworkOptions::FromText(text.substr(text.find('\n') + 1)), Error);  // num_views missing
  std::string bad = text;
  bad.replace(bad.find("num_depths=128"), 14, "num_depths=abc");
  EXPECT_THROW(NetworkOptions::FromText(bad), Error);
}

TEST(ConsistencyOptionsTest, Check) {
  ConsistencyOptions options;
  options.Check();
  options.depth_tau = 0.0;
  EXPECT_THROW(options.Check(), Error);
}

}  // namespace
}  // namespace network
}  // namespace mvs2
