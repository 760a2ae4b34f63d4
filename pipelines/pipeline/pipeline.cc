#include "pipelines/pipeline/pipeline.h"

#include <iomanip>
#include <sstream>

#include "core/progress.h"
#include "core/strings.h"
#include "pipelines/pipeline/runner.h"

namespace mvs2 {

PipelineSummary RunPipeline(const PipelineOptions& options) {
  pipeline::Pipeline pipeline(options);
  return pipeline.Run();
}

std::string FormatPipelineSummary(const PipelineSummary& summary) {
  std::ostringstream out;
  out << std::fixed << std::setprecision(2);
  if (summary.task) {
    for (const std::string& line : summary.slurm) out << line << "\n";
    return out.str();
  }
  if (summary.detached) {
    out << "Submitted (--detach): rerun the same command to follow the jobs or see the result:\n";
    for (const std::string& line : summary.slurm) out << "  " << line << "\n";
    return out.str();
  }
  out << "Summary:\n";
  out << "  images:     " << summary.num_input_images << " found, " << summary.registered_images.size()
      << " registered";
  if (!summary.dropped_images.empty()) out << " (not registered: " << JoinStrings(summary.dropped_images, ", ", 10) << ")";
  out << "\n";
  if (!summary.skipped_files.empty()) {
    out << "  skipped:    " << summary.skipped_files.size() << " non-image file(s): "
        << JoinStrings(summary.skipped_files, ", ", 10) << "\n";
  }
  out << "  depth maps: " << summary.num_depth_maps << "\n";
  out << "  points:     " << summary.num_points;
  if (!summary.fused_path.empty()) out << " (" << summary.fused_path << " + .vis)";
  out << "\n";
  if (!summary.mesh_path.empty()) out << "  mesh:       " << summary.mesh_path << "\n";
  if (!summary.report_path.empty()) out << "  report:     " << summary.report_path << "\n";
  out << "  stages:\n";
  for (const StageResult& stage : summary.stages) {
    out << "    " << std::left << std::setw(10) << stage.name << std::setw(8) << (stage.ran ? "ran" : "skipped")
        << std::right << std::setw(12) << Progress::FormatDuration(stage.seconds) << "  " << stage.detail << "\n";
  }
  for (const std::string& line : summary.memory) out << "  " << line << "\n";
  if (!summary.slurm.empty()) {
    out << "  slurm:\n";
    for (const std::string& line : summary.slurm) out << "    " << line << "\n";
  }
  out << "  total:      " << Progress::FormatDuration(summary.seconds) << ", peak memory " << summary.peak_memory_gb
      << " GB (mvs2-pipeline), " << summary.peak_child_memory_gb << " GB (largest colmap step)\n";
  return out.str();
}

}  // namespace mvs2
