#include "pipelines/pipeline/memory_plan.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <limits>
#include <sstream>

#include "core/error.h"
#include "core/file_io.h"
#include "core/strings.h"

namespace fs = std::filesystem;

namespace mvs2 {
namespace pipeline {

namespace {

constexpr double kGb = 1024.0 * 1024.0 * 1024.0;

// A number of bytes in a cgroup file ("max" = no limit).
std::optional<double> ReadCgroupBytes(const fs::path& path) {
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) return std::nullopt;
  std::istringstream in(ReadFile(path.string()));
  std::string word;
  if (!(in >> word) || word == "max") return std::nullopt;
  char* end = nullptr;
  const double bytes = std::strtod(word.c_str(), &end);
  if (end == word.c_str() || *end != '\0' || !(bytes >= 0)) return std::nullopt;
  // cgroup v1 writes "no limit" as a page-rounded 2^63.
  if (bytes >= 1e18) return std::nullopt;
  return bytes;
}

// What the process's cgroup still allows, in bytes: the tightest of its own and its parents' limits.
std::optional<double> CgroupHeadroom(const std::string& cgroup_file, const std::string& cgroup_root) {
  std::error_code ec;
  if (!fs::is_regular_file(cgroup_file, ec)) return std::nullopt;
  std::optional<double> headroom;
  for (const std::string& line : SplitString(ReadFile(cgroup_file), '\n')) {
    // v2 "0::/PATH"; v1 "ID:memory:/PATH" (or with more controllers, "ID:cpu,memory:/PATH").
    const size_t first = line.find(':'), second = line.find(':', first + 1);
    if (first == std::string::npos || second == std::string::npos) continue;
    const std::string controllers = line.substr(first + 1, second - first - 1);
    fs::path relative = line.substr(second + 1);
    relative = relative.relative_path();
    const bool v2 = controllers.empty();
    const std::vector<std::string> names = SplitString(controllers, ',');
    if (!v2 && std::find(names.begin(), names.end(), "memory") == names.end()) continue;
    const fs::path base = v2 ? fs::path(cgroup_root) : fs::path(cgroup_root) / "memory";
    for (fs::path dir = base / relative;; dir = dir.parent_path()) {
      const std::optional<double> limit = ReadCgroupBytes(dir / (v2 ? "memory.max" : "memory.limit_in_bytes"));
      const std::optional<double> usage = ReadCgroupBytes(dir / (v2 ? "memory.current" : "memory.usage_in_bytes"));
      if (limit) {
        const double left = std::max(0.0, *limit - usage.value_or(0.0));
        headroom = headroom ? std::min(*headroom, left) : left;
      }
      if (dir == base || !dir.has_relative_path() || dir.parent_path() == dir) break;
    }
  }
  return headroom;
}

std::string Gb(double gb) {
  std::ostringstream out;
  out << std::fixed << std::setprecision(gb < 0.1 ? 3 : 2) << gb << " GB";
  return out.str();
}

// What the code holds, in bytes (measured shapes, not guesses: see each line).
// LibTorch, the weights and the images a reference reads (a depth chunk of a 25-image ring at 160x120 peaked at
// 0.19 GB in its geometric pass, which loads no network work: docs/BENCHMARKS.md, "Scale").
constexpr double kDepthRuntimeBytes = 0.2 * kGb;
constexpr double kFusionRuntimeBytes = 0.1 * kGb;
// The dense view-pair accumulators of the view selection: a double score and an int count per pair.
constexpr double kPairBytes = 12.0;
// The sparse model in memory against its binary files: 2D points are 24 bytes in images.bin and in memory (plus
// vector headers); a process that reads the whole model holds it twice at one moment (its own and the view
// selection's), hence 2.5. A depth chunk reads no 2D points and one copy of the tracks (1.5).
constexpr double kWholeModelFactor = 2.5;
constexpr double kChunkModelFactor = 1.5;
// Fusion: the cache of loaded views (a reference and its neighbours, ColmapFusionOptions' 10, as maps of depth,
// normals, confidence, colour and the 16-byte packed pixel), the consumed-pixel bit of every view that can see
// the region, and the points (position, normal, colour, 2-4 visibility indices, key) at most one per
// min_num_pixels valid pixels.
constexpr double kFusionCachedViews = 11.0;
constexpr double kFusionCacheBytesPerPixel = 40.0;
constexpr double kPointBytes = 56.0;

double NetworkBytes(const SceneSize& s) {
  // The cost volume of one reference at 1/4 resolution: 8 feature channels of float on every plane, for the
  // group's warped features, the variance accumulators and the U-Net's first scale (6 such volumes), then the
  // refinement at full resolution (the grey images of its neighbours and its hypotheses' maps, and the
  // propagation's: the planes of the sweep before and its scores, 9 floats a pixel, and the stamps of the planes
  // each pixel scored, 10 bytes; a fallback pass adds its sources' grey images, and the first pass's scores and the
  // unconfirmed pixels, 2.5 floats a pixel).
  const double volume = s.pixels / 16.0 * std::max(s.num_depths, 1) * 8.0 * 4.0 * 6.0;
  const double refine =
      s.refine_views > 0 ? s.pixels * 4.0 * (2.0 * (s.refine_views + s.refine_fallback_views) + 2.0 +
                                            std::min(s.refine_wide, 16) + 8.0 +
                                            (s.refine_propagation > 0 ? 9.0 + 2.5 : 0.0) +
                                            (s.refine_fallback_views > 0 ? 2.5 : 0.0))
                         : 0.0;
  const double network = volume + refine + s.pixels * 3.0 * (std::max(s.num_views, 2) + 1.0) * 4.0;
  return s.network_budget_gb > 0 ? std::min(network, s.network_budget_gb * kGb) : network;
}

}  // namespace

MemoryBudget GetMemoryBudget(std::optional<double> max_memory_gb, const std::string& meminfo_path,
                             const std::string& cgroup_file, const std::string& cgroup_root) {
  MemoryBudget budget;
  if (max_memory_gb) {
    MVS2_CHECK(std::isfinite(*max_memory_gb) && *max_memory_gb > 0,
               "--max_memory must be a positive number of GB, got " << *max_memory_gb);
    budget.gb = *max_memory_gb;
    budget.source = "--max_memory";
    return budget;
  }
  MVS2_CHECK(fs::is_regular_file(meminfo_path), meminfo_path << ": cannot read the available memory (pass --max_memory GB)");
  std::optional<double> available;
  for (const std::string& line : SplitString(ReadFile(meminfo_path), '\n')) {
    if (line.rfind("MemAvailable:", 0) != 0) continue;
    std::istringstream in(line.substr(13));
    double kb = 0;
    std::string unit;
    if (in >> kb >> unit && unit == "kB" && kb >= 0) available = kb * 1024.0;
  }
  MVS2_CHECK(available, meminfo_path << ": no 'MemAvailable: N kB' line (pass --max_memory GB)");
  budget.gb = *available / kGb;
  budget.source = "MemAvailable of " + meminfo_path;
  const std::optional<double> cgroup = CgroupHeadroom(cgroup_file, cgroup_root);
  if (cgroup && *cgroup / kGb < budget.gb) {
    budget.gb = *cgroup / kGb;
    budget.source = "the limit of this process's cgroup, less its usage";
  }
  return budget;
}

double DepthMemoryGb(const SceneSize& s, int chunk_size) {
  const double n = s.num_images;
  const bool whole = chunk_size >= s.num_images;  // chunk_size 0: a chunk's part that does not depend on its size
  const double model = whole ? kWholeModelFactor * (s.images_file_bytes + s.points_file_bytes)
                             : kChunkModelFactor * s.points_file_bytes;
  // A chunk scores the pairs of its own rows (and those of their sources, at most as many again per block).
  const double pairs = (whole ? n * n : std::min(n, 2.0 * chunk_size) * n) * kPairBytes;
  return (kDepthRuntimeBytes + model + pairs + NetworkBytes(s)) / kGb;
}

double FusionMemoryGb(const SceneSize& s, int num_tiles) {
  const double n = s.num_images;
  const double model = kWholeModelFactor * (s.images_file_bytes + s.points_file_bytes) + n * n * kPairBytes;
  const double cache = kFusionCachedViews * s.pixels * kFusionCacheBytesPerPixel;
  const double masks = n * s.pixels / 8.0;
  const double points = n * s.pixels / std::max(2, s.min_num_pixels) * kPointBytes / std::max(1, num_tiles);
  return (kFusionRuntimeBytes + model + cache + masks + points) / kGb;
}

MemoryPlan PlanMemory(const SceneSize& scene, const MemoryBudget& budget) {
  MVS2_CHECK(scene.num_images >= 1, "PlanMemory: no images");
  MemoryPlan plan;
  plan.budget_gb = budget.gb;
  plan.budget_source = budget.source;
  const int n = scene.num_images;
  plan.depth_gb = DepthMemoryGb(scene, n);
  plan.fusion_gb = FusionMemoryGb(scene, 1);
  plan.chunk_size = n;
  plan.chunk_gb = plan.depth_gb;
  if (plan.depth_gb > budget.gb && n > 1) {
    // The largest chunk that fits, at most half the references (a chunk of all of them is the one process).
    // When none does, the largest whose share of the estimate (its pairs) is a tenth of the part that does not
    // shrink with the chunk: smaller chunks would cost their start-up for nothing.
    int size = 0;
    for (int c = (n + 1) / 2; c >= 1 && size == 0; --c) {
      if (DepthMemoryGb(scene, c) <= budget.gb) size = c;
    }
    if (size == 0) {
      const double fixed = DepthMemoryGb(scene, 0);
      size = 1;
      for (int c = (n + 1) / 2; c >= 1; --c) {
        if (DepthMemoryGb(scene, c) - fixed <= 0.1 * fixed) {
          size = c;
          break;
        }
      }
      plan.depth_over = true;
    }
    plan.chunk_size = size;
    plan.num_chunks = (n + size - 1) / size;
    plan.chunk_gb = DepthMemoryGb(scene, size);
  }
  plan.tile_gb = plan.fusion_gb;
  if (plan.fusion_gb > budget.gb) {
    // The fewest tiles that fit; when none does, the fewest whose share of the points is a tenth of the part
    // that does not shrink with the tiles.
    int tiles = 0;
    for (int t = 2; t <= kMaxTiles && tiles == 0; ++t) {
      if (FusionMemoryGb(scene, t) <= budget.gb) tiles = t;
    }
    if (tiles == 0) {
      const double fixed = FusionMemoryGb(scene, std::numeric_limits<int>::max());
      tiles = kMaxTiles;
      for (int t = 2; t <= kMaxTiles; ++t) {
        if (FusionMemoryGb(scene, t) - fixed <= 0.1 * fixed) {
          tiles = t;
          break;
        }
      }
      plan.fusion_over = true;
    }
    plan.num_tiles = tiles;
    plan.tile_gb = FusionMemoryGb(scene, tiles);
  }
  return plan;
}

std::string MemoryPlan::DepthLine() const {
  std::ostringstream out;
  out << "memory: depth needs about " << Gb(depth_gb) << " in one process, the budget is " << Gb(budget_gb) << " ("
      << budget_source << "): ";
  if (!depth_chunked()) {
    out << "one process";
  } else {
    out << "chunked path, " << num_chunks << " chunks of " << chunk_size << (chunk_size == 1 ? " reference" : " references")
        << " (photometric pass, then geometric pass), about " << Gb(chunk_gb) << " each";
    if (depth_over) out << ", still over the budget: no chunk fits it";
  }
  return out.str();
}

std::string MemoryPlan::FusionLine() const {
  std::ostringstream out;
  out << "memory: fusion needs about " << Gb(fusion_gb) << " in one process, the budget is " << Gb(budget_gb)
      << " (" << budget_source << "): ";
  if (!fusion_tiled()) {
    out << "one process";
  } else {
    out << "chunked path, " << num_tiles << " tiles merged into fused.ply, about " << Gb(tile_gb)
        << " each where a tile's views are a share of all";
    if (fusion_over) out << ", still over the budget: no tile fits it";
  }
  return out.str();
}

}  // namespace pipeline
}  // namespace mvs2
