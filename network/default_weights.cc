#include "network/default_weights.h"

#include <cstdlib>
#include <filesystem>
#include <sstream>

#include "core/error.h"
#include "core/file_io.h"

#ifndef MVS2_DEFAULT_WEIGHTS_SOURCE
#define MVS2_DEFAULT_WEIGHTS_SOURCE ""
#endif

namespace fs = std::filesystem;

namespace mvs2 {
namespace network {
std::vector<std::string> DefaultWeightsCandidates() {
  const char* env = std::getenv("MVS2_WEIGHTS");
  if (env != nullptr && *env != '\0') return {env};
  std::vector<std::string> candidates;
  const std::string source = MVS2_DEFAULT_WEIGHTS_SOURCE;
  if (!source.empty()) candidates.push_back(source);
  const std::string exe_dir = ExecutableDir();
  if (!exe_dir.empty()) {
    candidates.push_back((fs::path(exe_dir) / ".." / "share" / "mvs2" / "models" / "mvs2_default.pt")
                             .lexically_normal()
                             .string());
  }
  return candidates;
}

std::string DefaultWeightsPath() {
  const std::vector<std::string> candidates = DefaultWeightsCandidates();
  for (const std::string& path : candidates) {
    if (fs::is_regular_file(path)) return path;
  }
  std::ostringstream tried;
  for (size_t k = 0; k < candidates.size(); ++k) tried << (k ? ", " : "") << candidates[k];
  const bool from_env = std::getenv("MVS2_WEIGHTS") != nullptr && *std::getenv("MVS2_WEIGHTS") != '\0';
  MVS2_THROW("no network weights found (tried " << (from_env ? "$MVS2_WEIGHTS = " : "") << tried.str()
                                                << "); pass --weights PATH, set MVS2_WEIGHTS, or train them with "
                                                << "`mvs2 train` (see docs/training/)");
}

}  // namespace network
}  // namespace mvs2
