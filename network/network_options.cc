#include "network/network_options.h"

#include <cmath>
#include <map>
#include <sstream>

#include "core/error.h"

namespace mvs2 {
namespace network {

void NetworkOptions::Check() const {
  // Upper limits too: options also come from checkpoint files, and they size the model's tensors (channels
  // squared) and every forward pass (views, planes, iterations).
  auto in = [](const char* field, int value, int lo, int hi) {
    MVS2_CHECK(value >= lo && value <= hi,
               "NetworkOptions." << field << " must be in [" << lo << ", " << hi << "], got " << value);
  };
  in("num_views", num_views, 2, kMaxNumViews);
  in("num_depths", num_depths, 2, kMaxNumDepths);
  in("base_channels", base_channels, 1, kMaxChannels);
  in("feature_channels", feature_channels, 1, kMaxChannels);
  in("guidance_channels", guidance_channels, 1, kMaxChannels);
  in("regularizer_channels", regularizer_channels, 1, kMaxChannels);
  in("spn_iterations", spn_iterations, 0, kMaxSpnIterations);
}

std::string NetworkOptions::ToText() const {
  std::ostringstream out;
  out << "num_views=" << num_views << "\n"
      << "num_depths=" << num_depths << "\n"
      << "inverse_depth=" << (inverse_depth ? 1 : 0) << "\n"
      << "base_channels=" << base_channels << "\n"
      << "feature_channels=" << feature_channels << "\n"
      << "guidance_channels=" << guidance_channels << "\n"
      << "regularizer_channels=" << regularizer_channels << "\n"
      << "reference_features=" << (reference_features ? 1 : 0) << "\n"
      << "spn_iterations=" << spn_iterations << "\n"
      << "guided_upsampling=" << (guided_upsampling ? 1 : 0) << "\n";
  return out.str();
}

NetworkOptions NetworkOptions::FromText(const std::string& text) {
  std::map<std::string, int> values;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty()) continue;
    const size_t eq = line.find('=');
    MVS2_CHECK(eq != std::string::npos, "network options: line without '=': '" << line << "'");
    const std::string key = line.substr(0, eq);
    const std::string value = line.substr(eq + 1);
    std::istringstream value_in(value);
    int parsed = 0;
    value_in >> parsed;
    MVS2_CHECK(!value_in.fail() && value_in.eof(),
               "network options: value of '" << key << "' is not an integer: '" << value << "'");
    MVS2_CHECK(values.emplace(key, parsed).second, "network options: duplicate key '" << key << "'");
  }
  NetworkOptions options;
  auto take = [&values](const char* key) {
    auto it = values.find(key);
    MVS2_CHECK(it != values.end(), "network options: missing key '" << key << "'");
    const int value = it->second;
    values.erase(it);
    return value;
  };
  options.num_views = take("num_views");
  options.num_depths = take("num_depths");
  options.inverse_depth = take("inverse_depth") != 0;
  options.base_channels = take("base_channels");
  options.feature_channels = take("feature_channels");
  options.guidance_channels = take("guidance_channels");
  options.regularizer_channels = take("regularizer_channels");
  // Added after the first checkpoints (which all had the reference features): optional, default true.
  if (values.count("reference_features")) options.reference_features = take("reference_features") != 0;
  options.spn_iterations = take("spn_iterations");
  options.guided_upsampling = take("guided_upsampling") != 0;
  MVS2_CHECK(values.empty(), "network options: unknown key '" << values.begin()->first << "'");
  options.Check();
  return options;
}

void ConsistencyOptions::Check() const {
  MVS2_CHECK(std::isfinite(depth_tau) && depth_tau > 0.0,
             "ConsistencyOptions.depth_tau must be positive, got " << depth_tau);
  MVS2_CHECK(std::isfinite(pixel_tau), "ConsistencyOptions.pixel_tau must be finite, got " << pixel_tau);
  MVS2_CHECK(min_consistent_views >= 0,
             "ConsistencyOptions.min_consistent_views must not be negative, got " << min_consistent_views);
  MVS2_CHECK(std::isfinite(min_triangulation_angle_deg) && min_triangulation_angle_deg >= 0.0 &&
                 min_triangulation_angle_deg <= 180.0,
             "ConsistencyOptions.min_triangulation_angle_deg must be in [0, 180], got " << min_triangulation_angle_deg);
}

}  // namespace network
}  // namespace mvs2
