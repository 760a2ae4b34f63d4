#include "pipelines/stereo_fusion/stereo_fusion.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <limits>
#include <numeric>
#include <queue>
#include <sstream>

#include "colmap_plugin/dense_io.h"
#include "colmap_plugin/sparse_model.h"
#include "colmap_plugin/view_selection.h"
#include "core/depth_geometry.h"
#include "core/error.h"
#include "core/file_io.h"
#include "core/hash.h"
#include "core/progress.h"
#include "core/strings.h"

namespace fs = std::filesystem;

namespace mvs2 {

void StereoFusionOptions::Check() const {
  MVS2_CHECK(!workspace_path.empty(), "stereo_fusion: --workspace_path is required");
  MVS2_CHECK(input_type == "geometric" || input_type == "photometric",
             "stereo_fusion: --input_type must be geometric or photometric, got '" << input_type << "'");
  MVS2_CHECK_GE(check_num_images, 1, "stereo_fusion: --StereoFusion.check_num_images");
  fusion.Check();
  filters.Check();
  MVS2_CHECK((tile_index == 0 && num_tiles == 0) || (tile_index >= 1 && tile_index <= num_tiles),
             "stereo_fusion: --tile must be I/N with 1 <= I <= N, got " << tile_index << "/" << num_tiles);
  MVS2_CHECK(num_tiles == 0 || !filters.Enabled(),
             "stereo_fusion: with --tile the filters (sor_neighbors, voxel_size) run at mvs2 merge_fusion, over the "
             "merged cloud: give them there");
  MVS2_CHECK(std::isfinite(tile_overlap), "stereo_fusion: --tile_overlap must be a number");
}

std::pair<int, int> ParseTile(const std::string& text) {
  const std::optional<std::pair<int, int>> tile = ParseIntPair(text, '/');
  const bool ok = tile.has_value();
  const int index = ok ? tile->first : 0, count = ok ? tile->second : 0;
  MVS2_CHECK(ok && index >= 1 && index <= count,
             "stereo_fusion: --tile must be I/N with 1 <= I <= N (tile I of N), got '" << text << "'");
  return {index, count};
}

std::string TilePlyPath(const std::string& workspace, int index, int num_tiles) {
  return (fs::path(workspace) / "fusion_tiles" /
          ("tile-" + std::to_string(index) + "-of-" + std::to_string(num_tiles) + ".ply"))
      .string();
}

TilePartition MakeTilePartition(const std::vector<Eigen::Vector3d>& sparse_points, int num_tiles) {
  MVS2_CHECK_GE(num_tiles, 1, "number of fusion tiles");
  TilePartition partition;
  partition.num_tiles = num_tiles;
  if (!sparse_points.empty()) {
    for (int k = 0; k < 3; ++k) {
      std::vector<double> values;
      values.reserve(sparse_points.size());
      for (const Eigen::Vector3d& p : sparse_points) values.push_back(p[k]);
      std::sort(values.begin(), values.end());
      const size_t last = values.size() - 1;
      partition.box_min[k] = values[static_cast<size_t>(0.01 * last)];
      partition.box_max[k] = values[static_cast<size_t>(0.99 * last)];
    }
  }
  // Prime factors, largest first, each to the axis whose cells are longest.
  std::vector<int> factors;
  for (int n = num_tiles, p = 2; n > 1;) {
    if (n % p == 0) {
      factors.push_back(p);
      n /= p;
    } else {
      p = p * p > n ? n : p + 1;
    }
  }
  std::sort(factors.rbegin(), factors.rend());
  const Eigen::Vector3d extent = partition.box_max - partition.box_min;
  for (const int p : factors) {
    int axis = 0;
    for (int k = 1; k < 3; ++k) {
      if (extent[k] / partition.dims[k] > extent[axis] / partition.dims[axis]) axis = k;
    }
    partition.dims[axis] *= p;
  }
  return partition;
}

fusion::FusionTile TilePartition::Tile(int index, double overlap) const {
  MVS2_CHECK(index >= 1 && index <= num_tiles, "tile " << index << " of " << num_tiles);
  const int cell[3] = {(index - 1) % dims[0], ((index - 1) / dims[0]) % dims[1], (index - 1) / (dims[0] * dims[1])};
  constexpr double kInfinity = std::numeric_limits<double>::infinity();
  fusion::FusionTile tile;
  tile.active = true;
  for (int k = 0; k < 3; ++k) {
    // The same expression for a cell's upper face and its neighbour's lower one: the faces meet exactly.
    const auto face = [&](int i) { return box_min[k] + i * (box_max[k] - box_min[k]) / dims[k]; };
    tile.core_min[k] = cell[k] == 0 ? -kInfinity : face(cell[k]);
    tile.core_max[k] = cell[k] == dims[k] - 1 ? kInfinity : face(cell[k] + 1);
    tile.region_min[k] = tile.core_min[k] - overlap;
    tile.region_max[k] = tile.core_max[k] + overlap;
  }
  return tile;
}

Eigen::AlignedBox3d ReadBoundingBox(const std::string& path) {
  std::ifstream in(path);
  MVS2_CHECK(in.is_open(), path << ": cannot open the bounding box file");
  Eigen::Vector3d lo, hi;
  MVS2_CHECK(static_cast<bool>(in >> lo.x() >> lo.y() >> lo.z() >> hi.x() >> hi.y() >> hi.z()),
             path << ": expected six numbers 'min_x min_y min_z max_x max_y max_z'");
  MVS2_CHECK((lo.array() <= hi.array()).all(),
             path << ": the box minimum [" << lo.transpose() << "] exceeds its maximum [" << hi.transpose() << "]");
  return Eigen::AlignedBox3d(lo, hi);
}

namespace {

// For each fused image, the other fused images that share the most sparse points with it (COLMAP's
// neighbour choice for fusion), best first, ties to the earlier image, at most `max_neighbors`.
std::vector<std::vector<int>> NeighborsBySharedPoints(const colmap::Reconstruction& model,
                                                      const std::vector<int>& model_indices, int max_neighbors) {
  const std::vector<std::vector<colmap::ViewNeighbor>> pairs = colmap::ScoreViewPairs(model, {});
  std::vector<int> view_of_image(model.images.size(), -1);
  for (size_t v = 0; v < model_indices.size(); ++v) view_of_image[model_indices[v]] = static_cast<int>(v);
  std::vector<std::vector<int>> neighbors(model_indices.size());
  for (size_t v = 0; v < model_indices.size(); ++v) {
    std::vector<colmap::ViewNeighbor> shared;
    for (const colmap::ViewNeighbor& pair : pairs[model_indices[v]]) {
      if (pair.num_shared_points > 0 && view_of_image[pair.image] >= 0) shared.push_back(pair);
    }
    std::sort(shared.begin(), shared.end(), [&](const colmap::ViewNeighbor& a, const colmap::ViewNeighbor& b) {
      if (a.num_shared_points != b.num_shared_points) return a.num_shared_points > b.num_shared_points;
      return view_of_image[a.image] < view_of_image[b.image];
    });
    if (shared.size() > static_cast<size_t>(max_neighbors)) shared.resize(max_neighbors);
    for (const colmap::ViewNeighbor& pair : shared) neighbors[v].push_back(view_of_image[pair.image]);
  }
  return neighbors;
}

// How far a tile's region reaches past its core when --tile_overlap is not given. A point in the core finds
// the pixels that earlier points took; those points' reference pixels lie within one agreement distance of
// the pixels they took (at most max_depth_error x depth along the neighbour's ray plus max_reproj_error + 1
// pixels across), and whether they were fused depends in turn on points one more step away, so no finite overlap
// is exact in every case. One step at the farthest depth (a camera's distance to the farthest corner of the box)
// and the smallest focal length of the maps, times three: on stereo_fusion_test's rendered scene (noisy maps,
// 5% outliers; one step 0.30 units there), 4 tiles merge into the one-process bytes from an overlap of 0.3 units
// on (of 150,800 points, 0.1 leaves 1 extra point at the faces, 0.02 leaves 26, 0 leaves 672).
constexpr int kOverlapSteps = 3;

double AutomaticOverlap(const ViewSet& views, const TilePartition& partition, const fusion::FusionOptions& fusion,
                        double map_scale) {
  double farthest = 0.0, focal = std::numeric_limits<double>::infinity();
  for (const View& view : views) {
    const Eigen::Vector3d center = view.pose.center();
    for (int corner = 0; corner < 8; ++corner) {
      const Eigen::Vector3d p((corner & 1) ? partition.box_max.x() : partition.box_min.x(),
                              (corner & 2) ? partition.box_max.y() : partition.box_min.y(),
                              (corner & 4) ? partition.box_max.z() : partition.box_min.z());
      farthest = std::max(farthest, (p - center).norm());
    }
    focal = std::min(focal, std::min(view.camera.fx(), view.camera.fy()) * map_scale);
  }
  return kOverlapSteps * farthest * (fusion.max_depth_error + (fusion.max_reproj_error + 1.0) / focal);
}

// What a tile's points depend on, for the record merge_fusion compares: the partition, the options and the
// images fused (not the maps' bytes: tiles of one workspace fused from different maps are not detected).
std::string TileKey(const StereoFusionOptions& options, const fusion::FusionOptions& f, const TilePartition& partition,
                    double overlap, const ViewSet& views) {
  std::ostringstream key;
  key << "tiles " << partition.num_tiles << " dims " << partition.dims[0] << "x" << partition.dims[1] << "x"
      << partition.dims[2] << " box";
  for (int k = 0; k < 3; ++k) key << " " << FormatExact(partition.box_min[k]) << " " << FormatExact(partition.box_max[k]);
  key << " overlap " << FormatExact(overlap) << "|input " << options.input_type << " masks " << options.mask_path
      << " occlusion " << options.use_occlusion_maps << " check " << options.check_num_images << "|fusion "
      << f.min_num_pixels << " " << f.adaptive_min_num_pixels << " " << FormatExact(f.max_reproj_error) << " "
      << FormatExact(f.max_depth_error) << " " << FormatExact(f.max_normal_error) << " "
      << FormatExact(f.skip_clipped_margin) << " " << FormatExact(f.skip_flat_std) << " "
      << FormatExact(f.min_confidence) << " " << FormatExact(f.two_view_min_confidence) << " box";
  if (!f.bounding_box.isEmpty()) {
    for (int k = 0; k < 3; ++k) {
      key << " " << FormatExact(f.bounding_box.min()[k]) << " " << FormatExact(f.bounding_box.max()[k]);
    }
  }
  key << "|views";
  for (const View& view : views) key << " " << view.name;
  return HexDigest(Fnv1a64(key.str()));
}

std::string KeysPath(const std::string& ply) { return ply + ".keys"; }
std::string TileRecordPath(const std::string& ply) { return ply + ".tile"; }

// PLY.keys: u64 count, then the points' keys (fusion::FuseDepthMaps), little-endian as the .vis.
void WriteKeys(const std::string& path, const std::vector<uint64_t>& keys) {
  WriteFileAtomic(path, [&](std::ostream& out) {
    const uint64_t count = keys.size();
    out.write(reinterpret_cast<const char*>(&count), sizeof(count));
    out.write(reinterpret_cast<const char*>(keys.data()), static_cast<std::streamsize>(keys.size() * sizeof(uint64_t)));
  });
}

std::vector<uint64_t> ReadKeys(const std::string& path) {
  const std::string bytes = ReadFile(path);
  uint64_t count = 0;
  MVS2_CHECK(bytes.size() >= sizeof(count), path << ": truncated (no count)");
  std::memcpy(&count, bytes.data(), sizeof(count));
  MVS2_CHECK(bytes.size() == sizeof(count) + count * sizeof(uint64_t),
             path << ": holds " << (bytes.size() - sizeof(count)) << " bytes of keys, " << count << " keys announced");
  std::vector<uint64_t> keys(count);
  std::memcpy(keys.data(), bytes.data() + sizeof(count), count * sizeof(uint64_t));
  return keys;
}

}  // namespace

StereoFusionSummary RunStereoFusion(const StereoFusionOptions& options) {
  options.Check();
  const std::string& workspace = options.workspace_path;
  MVS2_CHECK(fs::is_directory(workspace), workspace << ": the workspace folder does not exist");
  const colmap::Reconstruction model = colmap::ReadSparseModel((fs::path(workspace) / "sparse").string());
  StereoFusionSummary summary;
  summary.output_path = !options.output_path.empty() ? options.output_path
                        : options.num_tiles > 0    ? TilePlyPath(workspace, options.tile_index, options.num_tiles)
                                                   : (fs::path(workspace) / "fused.ply").string();

  const std::string fusion_cfg = (fs::path(workspace) / "stereo" / "fusion.cfg").string();
  std::vector<std::string> names;
  if (fs::exists(fusion_cfg)) {
    names = colmap::ReadFusionConfig(fusion_cfg);
  } else {
    for (const colmap::Image& image : model.images) names.push_back(image.name);
    std::cout << "stereo_fusion: " << fusion_cfg << " not found, fusing all " << names.size() << " images"
              << std::endl;
  }

  ViewSet views;
  std::vector<int> model_indices;
  for (const std::string& name : names) {
    const int index = model.FindImageByName(name);
    MVS2_CHECK(index >= 0, fusion_cfg << ": image '" << name << "' is not in the sparse model");
    const std::string depth_path = colmap::MapPath(workspace, name, colmap::MapKind::kDepth, options.input_type);
    if (!fs::exists(depth_path)) {
      summary.skipped.push_back(name + ": no depth map " + depth_path);
      continue;
    }
    const colmap::Image& image = model.images[index];
    View view;
    view.name = name;
    view.camera = model.cameras.at(image.camera_id);
    view.pose = image.pose;
    views.Add(std::move(view));
    model_indices.push_back(index);
  }
  for (const std::string& skipped : summary.skipped) std::cout << "stereo_fusion: skipped " << skipped << std::endl;
  MVS2_CHECK(!views.empty(), workspace << ": no image has a " << options.input_type << " depth map to fuse");

  const auto neighbors = NeighborsBySharedPoints(model, model_indices, options.check_num_images);
  for (size_t v = 0; v < views.size(); ++v) {
    views[v].neighbors = neighbors[v];
    if (neighbors[v].empty()) std::cout << "stereo_fusion: warning: image '" << views[v].name
                                        << "' shares no sparse point with another fused image" << std::endl;
  }

  fusion::FusionOptions fusion_options = options.fusion;
  if (!options.bbox_path.empty()) fusion_options.bounding_box = ReadBoundingBox(options.bbox_path);

  const fusion::MapLoader loader = [&](int v) {
    const std::string& name = views[v].name;
    fusion::ViewMaps maps;
    maps.depth = colmap::ReadDepthMap(colmap::MapPath(workspace, name, colmap::MapKind::kDepth, options.input_type));
    const std::string normal_path = colmap::MapPath(workspace, name, colmap::MapKind::kNormal, options.input_type);
    maps.normals = fs::exists(normal_path) ? colmap::ReadNormalMap(normal_path)
                                           : NormalsFromDepth(maps.depth, views[v].camera);
    const std::string image_path = (fs::path(workspace) / "images" / name).string();
    maps.image = colmap::ReadImage(image_path);
    const std::string confidence_path = (fs::path(workspace) / "stereo" / "confidence_maps" / (name + ".bin")).string();
    // min_confidence needs the map; two_view_min_confidence only finds no confident pixel without it (COLMAP's
    // own workspaces have none).
    if (fusion_options.min_confidence > 0 || (fusion_options.two_view_min_confidence > 0 && fs::exists(confidence_path))) {
      maps.confidence = colmap::ReadDepthMap(confidence_path);
    }
    const std::string occlusion_path = (fs::path(workspace) / "stereo" / "occlusion_maps" / (name + ".bin")).string();
    if (!options.mask_path.empty()) {
      maps.mask = colmap::ReadMask((fs::path(options.mask_path) / (name + ".png")).string());
    }
    if (options.use_occlusion_maps && fs::exists(occlusion_path)) {
      const DepthMap occlusion = colmap::ReadDepthMap(occlusion_path);
      MVS2_CHECK(occlusion.width() == maps.depth.width() && occlusion.height() == maps.depth.height(),
                 occlusion_path << ": size " << occlusion.width() << "x" << occlusion.height()
                                << " differs from the depth map's " << maps.depth.width() << "x" << maps.depth.height());
      if (maps.mask.empty()) {
        maps.mask.Resize(occlusion.width(), occlusion.height(), 255);
      }
      MVS2_CHECK(maps.mask.width() == occlusion.width() && maps.mask.height() == occlusion.height(),
                 options.mask_path << "/" << name << ".png: a mask combined with occlusion maps must have the "
                                   << "depth map's size");
      for (int r = 0; r < occlusion.height(); ++r)
        for (int c = 0; c < occlusion.width(); ++c)
          if (occlusion.at(r, c) > 0.5f) maps.mask.at(r, c) = 0;
    }
    return maps;
  };

  TilePartition partition;
  if (options.num_tiles > 0) {
    std::vector<Eigen::Vector3d> sparse_points;
    sparse_points.reserve(model.points3D.size());
    for (const colmap::Point3D& point : model.points3D) sparse_points.push_back(point.xyz);
    partition = MakeTilePartition(sparse_points, options.num_tiles);
    summary.tile_overlap = options.tile_overlap;
    if (summary.tile_overlap < 0) {
      // The maps' resolution against the cameras' (max_image_size), from the first map.
      const DepthMap first = loader(0).depth;
      summary.tile_overlap = AutomaticOverlap(views, partition, fusion_options,
                                              static_cast<double>(first.width()) / views[0].camera.width());
    }
    fusion_options.tile = partition.Tile(options.tile_index, summary.tile_overlap);
    summary.tile = fusion_options.tile;
    std::cout << "stereo_fusion: tile " << options.tile_index << "/" << options.num_tiles << " of a "
              << partition.dims[0] << "x" << partition.dims[1] << "x" << partition.dims[2] << " grid over ["
              << partition.box_min.transpose() << "] - [" << partition.box_max.transpose() << "], core ["
              << summary.tile.core_min.transpose() << "] - [" << summary.tile.core_max.transpose() << "], overlap "
              << summary.tile_overlap << std::endl;
  }
  std::vector<uint64_t> keys;
  PointCloud points =
      fusion::FuseDepthMaps(views, loader, fusion_options, &summary.stats, options.num_tiles > 0 ? &keys : nullptr);
  summary.num_images = views.size();
  summary.num_points_before_filters = points.size();
  // Fused-view indices to model image indices; the lists stay sorted when fusion.cfg follows the model's order.
  for (uint32_t& v : points.visibility) v = static_cast<uint32_t>(model_indices[v]);
  if (!std::is_sorted(model_indices.begin(), model_indices.end())) {
    for (size_t i = 0; i < points.size(); ++i) std::sort(points.VisibilityBegin(i), points.VisibilityEnd(i));
  }
  if (options.filters.Enabled()) points = fusion::FilterPoints(points, options.filters);
  summary.num_points = points.size();
  if (options.num_tiles == 0) {
    colmap::WriteFusedPly(summary.output_path, points);
    return summary;
  }
  // A tile: keys, points, then the record that says they are complete (merge_fusion reads only recorded tiles).
  CreateDirectories(fs::path(summary.output_path).parent_path().string());
  fs::remove(TileRecordPath(summary.output_path));
  WriteKeys(KeysPath(summary.output_path), keys);
  colmap::WriteFusedPly(summary.output_path, points);
  std::ostringstream record;
  record << "tile=" << options.tile_index << "/" << options.num_tiles
         << "\nkey=" << TileKey(options, fusion_options, partition, summary.tile_overlap, views)
         << "\npoints=" << points.size() << "\nviews_outside=" << summary.stats.num_views_outside_tile << "\n";
  WriteTextFileAtomic(TileRecordPath(summary.output_path), record.str());
  return summary;
}

namespace {

struct TileRecord {
  int index = 0, num_tiles = 0;
  std::string key;
  size_t points = 0;
};

TileRecord ReadTileRecord(const std::string& path) {
  MVS2_CHECK(fs::is_regular_file(path), path << ": missing: the tile was not fused, or its run did not finish");
  TileRecord record;
  bool has_points = false;
  std::istringstream lines(ReadFile(path));
  std::string line;
  while (std::getline(lines, line)) {
    if (line.rfind("tile=", 0) == 0) {
      const auto [index, count] = ParseTile(line.substr(5));
      record.index = index;
      record.num_tiles = count;
    } else if (line.rfind("key=", 0) == 0) {
      record.key = line.substr(4);
    } else if (line.rfind("points=", 0) == 0) {
      record.points = std::stoull(line.substr(7));
      has_points = true;
    }
  }
  MVS2_CHECK(record.index > 0 && !record.key.empty() && has_points, path << ": not a tile record (tile=, key=, points=)");
  return record;
}

}  // namespace

MergeFusionSummary RunMergeFusion(const MergeFusionOptions& options) {
  const auto start = std::chrono::steady_clock::now();
  MVS2_CHECK(!options.workspace_path.empty(), "merge_fusion: --workspace_path is required");
  options.filters.Check();
  const std::string dir =
      options.input_path.empty() ? (fs::path(options.workspace_path) / "fusion_tiles").string() : options.input_path;
  MVS2_CHECK(fs::is_directory(dir), dir << ": the folder of fusion tiles does not exist");
  int num_tiles = options.num_tiles;
  if (num_tiles == 0) {
    std::vector<int> found;
    for (const auto& entry : fs::directory_iterator(dir)) {
      const std::string name = entry.path().filename().string();
      const size_t of = name.find("-of-");
      if (name.rfind("tile-", 0) != 0 || of == std::string::npos || name.size() < 9 ||
          name.substr(name.size() - 9) != ".ply.tile") {
        continue;
      }
      const int n = std::atoi(name.c_str() + of + 4);
      if (n > 0 && std::find(found.begin(), found.end(), n) == found.end()) found.push_back(n);
    }
    MVS2_CHECK(!found.empty(), dir << ": no tile records (tile-I-of-N.ply.tile): run mvs2 stereo_fusion --tile I/N");
    std::sort(found.begin(), found.end());
    MVS2_CHECK(found.size() == 1, dir << ": tiles of " << found.size() << " partitions (N = " << found.front()
                                      << ", " << found.back() << ", ...): give --num_tiles");
    num_tiles = found.front();
  }
  MergeFusionSummary summary;
  summary.num_tiles = num_tiles;
  summary.output_path = options.output_path.empty() ? (fs::path(options.workspace_path) / "fused.ply").string()
                                                    : options.output_path;

  // Every tile's points, in key order within it; then a merge by key, which is the one process's order.
  std::vector<std::vector<FusedPoint>> tiles(num_tiles);
  std::vector<std::vector<uint64_t>> keys(num_tiles);
  std::string key;
  size_t total = 0;
  Progress progress("merge_fusion", num_tiles);
  for (int t = 0; t < num_tiles; ++t) {
    const std::string ply = (fs::path(dir) / ("tile-" + std::to_string(t + 1) + "-of-" + std::to_string(num_tiles) +
                                              ".ply")).string();
    const TileRecord record = ReadTileRecord(TileRecordPath(ply));
    MVS2_CHECK(record.index == t + 1 && record.num_tiles == num_tiles,
               TileRecordPath(ply) << ": records tile " << record.index << "/" << record.num_tiles);
    if (t == 0) key = record.key;
    MVS2_CHECK(record.key == key, TileRecordPath(ply) << ": from another partition, options or set of images than "
                                                      << "tile 1 (key " << record.key << ", tile 1's " << key
                                                      << "): fuse every tile again with the same options");
    tiles[t] = colmap::ReadFusedPly(ply);
    keys[t] = ReadKeys(KeysPath(ply));
    MVS2_CHECK(tiles[t].size() == record.points && keys[t].size() == record.points,
               ply << ": " << tiles[t].size() << " points and " << keys[t].size() << " keys, its record says "
                   << record.points);
    MVS2_CHECK(std::is_sorted(keys[t].begin(), keys[t].end()), KeysPath(ply) << ": keys out of order");
    total += tiles[t].size();
    progress.Step(ply + " (" + std::to_string(tiles[t].size()) + " points)");
  }
  PointCloud merged;
  merged.Reserve(total, 0);
  using Head = std::pair<uint64_t, int>;  // key, tile
  std::priority_queue<Head, std::vector<Head>, std::greater<Head>> heads;
  std::vector<size_t> next(num_tiles, 0);
  for (int t = 0; t < num_tiles; ++t)
    if (!keys[t].empty()) heads.push({keys[t][0], t});
  uint64_t previous = 0;
  int previous_tile = -1;
  while (!heads.empty()) {
    const auto [point_key, t] = heads.top();
    heads.pop();
    MVS2_CHECK(previous_tile < 0 || point_key != previous,
               dir << ": tiles " << previous_tile + 1 << " and " << t + 1 << " both hold the point of view "
                   << (point_key >> 32) << " pixel " << (point_key & 0xffffffffu)
                   << ": not tiles of one partition");
    previous = point_key;
    previous_tile = t;
    merged.Add(tiles[t][next[t]]);
    if (++next[t] < keys[t].size()) heads.push({keys[t][next[t]], t});
  }
  tiles.clear();
  summary.num_points_before_filters = merged.size();
  if (options.filters.Enabled()) merged = fusion::FilterPoints(merged, options.filters);
  summary.num_points = merged.size();
  colmap::WriteFusedPly(summary.output_path, merged);
  summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return summary;
}

}  // namespace mvs2
