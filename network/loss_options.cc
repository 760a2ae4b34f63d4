#include "network/loss_options.h"

#include <cmath>
#include <iomanip>
#include <limits>
#include <map>
#include <sstream>

#include "core/error.h"

namespace mvs2 {
namespace network {
namespace {

void CheckWeight(double value, const char* name) {
  MVS2_CHECK(std::isfinite(value) && value >= 0.0,
             "LossOptions." << name << " must be finite and not negative, got " << value);
}

}  // namespace

void LossOptions::Check() const {
  CheckWeight(unary_weight, "unary_weight");
  CheckWeight(smoothness_weight, "smoothness_weight");
  CheckWeight(l1_weight, "l1_weight");
  CheckWeight(gradient_weight, "gradient_weight");
  CheckWeight(ssim_weight, "ssim_weight");
  CheckWeight(census_weight, "census_weight");
  CheckWeight(image_consistency_weight, "image_consistency_weight");
  CheckWeight(depth_consistency_weight, "depth_consistency_weight");
  CheckWeight(smoothness_alpha1, "smoothness_alpha1");
  CheckWeight(smoothness_alpha2, "smoothness_alpha2");
  MVS2_CHECK(census_window >= 3 && census_window % 2 == 1,
             "LossOptions.census_window must be odd and at least 3, got " << census_window);
  MVS2_CHECK(std::isfinite(occlusion_depth_tau) && occlusion_depth_tau > 0.0,
             "LossOptions.occlusion_depth_tau must be positive, got " << occlusion_depth_tau);
  MVS2_CHECK(std::isfinite(occlusion_pixel_tau),
             "LossOptions.occlusion_pixel_tau must be finite, got " << occlusion_pixel_tau);
  MVS2_CHECK(std::isfinite(min_mask_coverage) && min_mask_coverage >= 0.0 && min_mask_coverage <= 1.0,
             "LossOptions.min_mask_coverage must be in [0, 1], got " << min_mask_coverage);
}

std::string LossOptions::ToText() const {
  std::ostringstream out;
  out << std::setprecision(std::numeric_limits<double>::max_digits10);
  out << "use_unary=" << (use_unary ? 1 : 0) << "\n"
      << "use_smoothness=" << (use_smoothness ? 1 : 0) << "\n"
      << "use_image_consistency=" << (use_image_consistency ? 1 : 0) << "\n"
      << "use_depth_consistency=" << (use_depth_consistency ? 1 : 0) << "\n"
      << "use_brightness_consistency=" << (use_brightness_consistency ? 1 : 0) << "\n"
      << "unary_weight=" << unary_weight << "\n"
      << "smoothness_weight=" << smoothness_weight << "\n"
      << "l1_weight=" << l1_weight << "\n"
      << "gradient_weight=" << gradient_weight << "\n"
      << "ssim_weight=" << ssim_weight << "\n"
      << "census_weight=" << census_weight << "\n"
      << "image_consistency_weight=" << image_consistency_weight << "\n"
      << "depth_consistency_weight=" << depth_consistency_weight << "\n"
      << "smoothness_alpha1=" << smoothness_alpha1 << "\n"
      << "smoothness_alpha2=" << smoothness_alpha2 << "\n"
      << "census_window=" << census_window << "\n"
      << "use_occlusion_mask=" << (use_occlusion_mask ? 1 : 0) << "\n"
      << "occlusion_depth_tau=" << occlusion_depth_tau << "\n"
      << "occlusion_pixel_tau=" << occlusion_pixel_tau << "\n"
      << "min_mask_coverage=" << min_mask_coverage << "\n";
  return out.str();
}

LossOptions LossOptions::FromText(const std::string& text) {
  std::map<std::string, double> values;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty()) continue;
    const size_t eq = line.find('=');
    MVS2_CHECK(eq != std::string::npos, "loss options: line without '=': '" << line << "'");
    const std::string key = line.substr(0, eq);
    const std::string value = line.substr(eq + 1);
    std::istringstream value_in(value);
    double parsed = 0.0;
    value_in >> parsed;
    MVS2_CHECK(!value_in.fail() && value_in.eof(),
               "loss options: value of '" << key << "' is not a number: '" << value << "'");
    MVS2_CHECK(values.emplace(key, parsed).second, "loss options: duplicate key '" << key << "'");
  }
  auto take = [&values](const char* key) {
    auto it = values.find(key);
    MVS2_CHECK(it != values.end(), "loss options: missing key '" << key << "'");
    const double value = it->second;
    values.erase(it);
    return value;
  };
  auto take_bool = [&take](const char* key) {
    const double value = take(key);
    MVS2_CHECK(value == 0.0 || value == 1.0, "loss options: '" << key << "' must be 0 or 1, got " << value);
    return value != 0.0;
  };
  auto take_int = [&take](const char* key) {
    const double value = take(key);
    MVS2_CHECK(value == std::floor(value) && std::abs(value) < 1e9,
               "loss options: '" << key << "' must be an integer, got " << value);
    return static_cast<int>(value);
  };
  LossOptions options;
  options.use_unary = take_bool("use_unary");
  options.use_smoothness = take_bool("use_smoothness");
  options.use_image_consistency = take_bool("use_image_consistency");
  options.use_depth_consistency = take_bool("use_depth_consistency");
  options.use_brightness_consistency = take_bool("use_brightness_consistency");
  options.unary_weight = take("unary_weight");
  options.smoothness_weight = take("smoothness_weight");
  options.l1_weight = take("l1_weight");
  options.gradient_weight = take("gradient_weight");
  options.ssim_weight = take("ssim_weight");
  options.census_weight = take("census_weight");
  options.image_consistency_weight = take("image_consistency_weight");
  options.depth_consistency_weight = take("depth_consistency_weight");
  options.smoothness_alpha1 = take("smoothness_alpha1");
  options.smoothness_alpha2 = take("smoothness_alpha2");
  options.census_window = take_int("census_window");
  options.use_occlusion_mask = take_bool("use_occlusion_mask");
  options.occlusion_depth_tau = take("occlusion_depth_tau");
  options.occlusion_pixel_tau = take("occlusion_pixel_tau");
  options.min_mask_coverage = take("min_mask_coverage");
  MVS2_CHECK(values.empty(), "loss options: unknown key '" << values.begin()->first << "'");
  options.Check();
  return options;
}

LossOptions LossOptions::Ablation(const std::string& name) {
  LossOptions options;
  if (name == "full") return options;
  if (name == "no_consistency") {
    options.use_image_consistency = false;
    options.use_depth_consistency = false;
    options.use_brightness_consistency = false;
  } else if (name == "bc_only") {
    options.use_image_consistency = false;
    options.use_depth_consistency = false;
  } else if (name == "cc_only") {
    options.use_brightness_consistency = false;
  } else {
    MVS2_THROW("loss ablation '" << name << "' is unknown; known: full, no_consistency, bc_only, cc_only");
  }
  return options;
}

}  // namespace network
}  // namespace mvs2
