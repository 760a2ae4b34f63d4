// Stage records: OUT/.mvs2/NAME.done, "option.KEY=VALUE" lines (what the stage depended on), then
// "result.KEY=VALUE" lines (what the summary needs when the stage is skipped next time), "seconds=" and a
// closing "end=1". A rerun trusts a stage whose record is complete and whose options are the current ones.
#pragma once

#include <map>
#include <optional>
#include <string>
#include <utility>
#include <vector>

namespace mvs2 {
namespace pipeline {

using KeyValues = std::vector<std::pair<std::string, std::string>>;

struct StageRecord {
  KeyValues options;
  std::map<std::string, std::string> results;
  double seconds = 0.0;
};

// All stage names in order; records of a stage and of every later one are removed before it runs.
inline constexpr const char* kAllStages[] = {"check", "sfm", "undistort", "align", "depth", "fusion", "mesh", "report"};

// OUT/.mvs2/STAGE.done
std::string RecordPath(const std::string& out, const std::string& stage);

// nullopt when the file is missing or has no closing line (not a record this code wrote).
std::optional<StageRecord> ReadRecord(const std::string& path);

// Atomically (core/file_io.h).
void WriteRecord(const std::string& path, const StageRecord& record);

}  // namespace pipeline
}  // namespace mvs2
