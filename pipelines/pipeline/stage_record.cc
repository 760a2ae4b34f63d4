#include "pipelines/pipeline/stage_record.h"

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "core/file_io.h"
#include "core/strings.h"

namespace fs = std::filesystem;

namespace mvs2 {
namespace pipeline {

std::string RecordPath(const std::string& out, const std::string& stage) {
  return (fs::path(out) / ".mvs2" / (stage + ".done")).string();
}

std::optional<StageRecord> ReadRecord(const std::string& path) {
  std::ifstream in(path);
  if (!in.is_open()) return std::nullopt;
  StageRecord record;
  std::string line;
  bool complete = false;
  while (std::getline(in, line)) {
    const size_t eq = line.find('=');
    if (eq == std::string::npos) continue;
    const std::string key = line.substr(0, eq), value = line.substr(eq + 1);
    if (key.rfind("option.", 0) == 0) record.options.emplace_back(key.substr(7), value);
    else if (key.rfind("result.", 0) == 0) record.results[key.substr(7)] = value;
    else if (key == "seconds") record.seconds = std::atof(value.c_str());
    else if (key == "end") complete = true;
  }
  // Records are written atomically; a record without its last line is not one this code wrote.
  if (!complete) return std::nullopt;
  return record;
}

void WriteRecord(const std::string& path, const StageRecord& record) {
  std::ostringstream text;
  for (const auto& kv : record.options) text << "option." << kv.first << "=" << kv.second << "\n";
  for (const auto& kv : record.results) text << "result." << kv.first << "=" << kv.second << "\n";
  text << "seconds=" << FormatExact(record.seconds) << "\nend=1\n";
  WriteTextFileAtomic(path, text.str());
}

}  // namespace pipeline
}  // namespace mvs2
