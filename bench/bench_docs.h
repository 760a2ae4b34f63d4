// Shared by the benchmarks: docs/BENCHMARKS.md upkeep (each owns one "## ..." section and rewrites only it) and
// the scratch folder of a run.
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

// The scratch folder of one run: `given` (--work DIR) when not empty, created and kept; else a fresh folder
// $TMPDIR/mvs2-NAME-XXXXXX of this run's own, removed when the object dies, so that two runs never share files.
class ScratchDir {
 public:
  ScratchDir(const std::string& name, const std::string& given) : keep_(!given.empty()) {
    if (keep_) {
      path_ = given;
      CreateDirectories(path_);
      return;
    }
    path_ = CreateTemporaryDirectory(name);
  }
  ~ScratchDir() {
    if (keep_) return;
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  ScratchDir(const ScratchDir&) = delete;
  ScratchDir& operator=(const ScratchDir&) = delete;
  const std::string& path() const { return path_; }

 private:
  bool keep_;
  std::string path_;
};

}  // namespace bench
}  // namespace mvs2
