#include "core/error.h"

#include <cstring>

namespace mvs2 {
namespace internal {

namespace {
// __FILE__ is absolute in CMake builds; users and logs only need the project-relative path.
const char* TrimSourcePath(const char* file) {
  static const char* kLayers[] = {"/core/", "/colmap_plugin/", "/network/", "/fusion/",
                                  "/pipelines/", "/tests/", "/examples/", "/bench/"};
  const char* best = nullptr;
  for (const char* layer : kLayers) {
    const char* hit = std::strstr(file, layer);
    while (hit != nullptr) {
      if (best == nullptr || hit > best) best = hit;
      hit = std::strstr(hit + 1, layer);
    }
  }
  return best != nullptr ? best + 1 : file;
}
}  // namespace

std::string FormatCheckFailure(const char* file, int line, const char* condition, const std::string& message) {
  std::ostringstream out;
  out << TrimSourcePath(file) << ":" << line << ": " << message;
  if (condition != nullptr) out << " [check failed: " << condition << "]";
  return out.str();
}

void ThrowCheckFailure(const char* file, int line, const char* condition, const std::string& message) {
  throw Error(FormatCheckFailure(file, line, condition, message));
}

}  // namespace internal
}  // namespace mvs2
