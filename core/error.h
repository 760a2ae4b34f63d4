// Errors and checks shared by every layer.
//
// Bad input throws mvs2::Error whose message names where the check sits (file:line), the entity that was
// checked (a file, a record, an option) and the offending value. Executables catch it in main, print one
// line and exit non-zero; nothing is skipped silently.
#pragma once

#include <sstream>
#include <stdexcept>
#include <string>

namespace mvs2 {

class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& message) : std::runtime_error(message) {}
};

namespace internal {
// "core/camera.cc:42: <message> [check failed: <condition>]". The file is trimmed to the project-relative part.
std::string FormatCheckFailure(const char* file, int line, const char* condition, const std::string& message);
[[noreturn]] void ThrowCheckFailure(const char* file, int line, const char* condition, const std::string& message);
}  // namespace internal

}  // namespace mvs2

// MVS2_CHECK(cond, stream expression): throws mvs2::Error when cond is false. The message is built with
// operator<< only on failure, e.g. MVS2_CHECK(w > 0, path << ": width must be positive, got " << w).
#define MVS2_CHECK(cond, ...)                                                             \
  do {                                                                                    \
    if (!(cond)) {                                                                        \
      std::ostringstream mvs2_check_stream_;                                              \
      mvs2_check_stream_ << __VA_ARGS__;                                                  \
      ::mvs2::internal::ThrowCheckFailure(__FILE__, __LINE__, #cond, mvs2_check_stream_.str()); \
    }                                                                                     \
  } while (false)

// MVS2_THROW(stream expression): unconditional failure with the same formatting.
#define MVS2_THROW(...)                                                         \
  do {                                                                          \
    std::ostringstream mvs2_check_stream_;                                      \
    mvs2_check_stream_ << __VA_ARGS__;                                          \
    ::mvs2::internal::ThrowCheckFailure(__FILE__, __LINE__, nullptr, mvs2_check_stream_.str()); \
  } while (false)

// Binary comparisons that print both values: MVS2_CHECK_EQ(a, b, context).
#define MVS2_CHECK_OP_(a, b, op, ...)                                                          \
  do {                                                                                         \
    const auto& mvs2_a_ = (a);                                                                 \
    const auto& mvs2_b_ = (b);                                                                 \
    if (!(mvs2_a_ op mvs2_b_)) {                                                               \
      std::ostringstream mvs2_check_stream_;                                                   \
      mvs2_check_stream_ << __VA_ARGS__ << " (" #a " = " << mvs2_a_ << ", " #b " = " << mvs2_b_ << ")"; \
      ::mvs2::internal::ThrowCheckFailure(__FILE__, __LINE__, #a " " #op " " #b, mvs2_check_stream_.str()); \
    }                                                                                          \
  } while (false)

#define MVS2_CHECK_EQ(a, b, ...) MVS2_CHECK_OP_(a, b, ==, __VA_ARGS__)
#define MVS2_CHECK_NE(a, b, ...) MVS2_CHECK_OP_(a, b, !=, __VA_ARGS__)
#define MVS2_CHECK_LT(a, b, ...) MVS2_CHECK_OP_(a, b, <, __VA_ARGS__)
#define MVS2_CHECK_LE(a, b, ...) MVS2_CHECK_OP_(a, b, <=, __VA_ARGS__)
#define MVS2_CHECK_GT(a, b, ...) MVS2_CHECK_OP_(a, b, >, __VA_ARGS__)
#define MVS2_CHECK_GE(a, b, ...) MVS2_CHECK_OP_(a, b, >=, __VA_ARGS__)
