// Whether a scene's depth and fusion stages fit in the memory of this machine, and if not, how to cut them:
// depth in chunks of references (patch_match_stereo --image_range, photometric pass then geometric pass), fusion
// in tiles (stereo_fusion --tile I/N, then merge_fusion). The local executor asks this before each of the two
// stages (docs/PIPELINE.md, "Memory").
//
// The estimates are of the structures that grow with the scene, from the sizes in memory of what the code holds
// (the numbers are in memory_plan.cc, with what they stand for); the network's own working set is bounded by its
// budget (--memory_budget_gb) and counted as that bound.
#pragma once

#include <optional>
#include <string>

namespace mvs2 {
namespace pipeline {

// The memory this process may use, in GB, and where that figure came from.
struct MemoryBudget {
  double gb = 0.0;
  std::string source;  // "--max_memory", "MemAvailable of /proc/meminfo", "the cgroup's memory.max"
};

// `max_memory_gb` when given; else the smaller of MemAvailable (`meminfo_path`) and what the process's cgroup
// (`cgroup_root` + the path of /proc/self/cgroup, v2 memory.max - memory.current, or v1 limit_in_bytes -
// usage_in_bytes) still allows. Throws naming the file when MemAvailable cannot be read.
MemoryBudget GetMemoryBudget(std::optional<double> max_memory_gb, const std::string& meminfo_path = "/proc/meminfo",
                             const std::string& cgroup_file = "/proc/self/cgroup",
                             const std::string& cgroup_root = "/sys/fs/cgroup");

struct SceneSize {
  int num_images = 0;         // registered images (every one a possible reference)
  double pixels = 0.0;        // of the largest undistorted image
  double images_file_bytes = 0.0;  // the sparse model's images file (2D points of every image)
  double points_file_bytes = 0.0;  // and its points3D file (tracks)
  int num_depths = 0;         // network planes
  int num_views = 2;          // sources per reference (0 = the weights' group size minus one: 2)
  int refine_views = 0;
  int refine_wide = 0;
  int refine_propagation = 0;
  int refine_fallback_views = 0;
  double network_budget_gb = 4.0;  // --memory_budget_gb (<= 0: unbounded)
  int min_num_pixels = 3;          // fusion: views that must agree on a point
};

// Estimates in GB.
double DepthMemoryGb(const SceneSize& scene, int chunk_size);  // one process over `chunk_size` references
double FusionMemoryGb(const SceneSize& scene, int num_tiles);  // one tile of num_tiles (1 = the whole scene)

struct MemoryPlan {
  double budget_gb = 0.0;
  std::string budget_source;
  double depth_gb = 0.0, fusion_gb = 0.0;  // the whole scene in one process
  int chunk_size = 0, num_chunks = 1;      // num_chunks 1: depth in one process
  double chunk_gb = 0.0;
  int num_tiles = 1;                       // 1: fusion in one process
  double tile_gb = 0.0;
  // The depth chunk or fusion tile does not fit even at the smallest size (one reference, kMaxTiles tiles).
  bool depth_over = false, fusion_over = false;
  bool depth_chunked() const { return num_chunks > 1; }
  bool fusion_tiled() const { return num_tiles > 1; }
  // One line for the log and the summary: estimates against the budget, and what was chosen.
  std::string DepthLine() const;
  std::string FusionLine() const;
};

// The most tiles the local executor cuts the fusion into.
constexpr int kMaxTiles = 64;

MemoryPlan PlanMemory(const SceneSize& scene, const MemoryBudget& budget);

}  // namespace pipeline
}  // namespace mvs2
