// docs/BENCHMARKS.md upkeep shared by the benchmarks: each owns one "## ..." section and rewrites only it.
#pragma once

#include <filesystem>
#include <string>

#include "core/file_io.h"

namespace mvs2 {
namespace bench {

// Replaces the section of `docs` that starts with `heading` (up to the next "## " heading) by `section`, or
// appends `section` when there is none; the file is written atomically and created when missing.
inline void ReplaceSection(const std::string& docs, const std::string& heading, const std::string& section) {
  std::string text = std::filesystem::exists(docs) ? ReadFile(docs) : "# Benchmarks\n\n";
  const size_t begin = text.find(heading);
  if (begin == std::string::npos) {
    if (!text.empty() && text.back() != '\n') text += "\n";
    text += "\n" + section;
  } else {
    const size_t end = text.find("\n## ", begin + heading.size());
    text.replace(begin, end == std::string::npos ? std::string::npos : end + 1 - begin, section);
  }
  WriteTextFileAtomic(docs, text);
}

}  // namespace bench
}  // namespace mvs2
