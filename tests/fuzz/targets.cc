#include "tests/fuzz/targets.h"

#include <unistd.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>

#include <tiffio.h>

#include "colmap_plugin/consistency_graph.h"
#include "colmap_plugin/dense_io.h"
#include "colmap_plugin/image_codecs.h"
#include "colmap_plugin/model_stats.h"
#include "colmap_plugin/ply_io.h"
#include "colmap_plugin/sparse_model.h"
#include "colmap_plugin/view_selection.h"
#include "core/error.h"
#include "core/file_io.h"

namespace fs = std::filesystem;

namespace mvs2 {
namespace fuzz {
namespace {

// One folder per process (libFuzzer's -fork and -jobs run several), under $TMPDIR, else in memory where
// /dev/shm exists: the readers take paths, so every input becomes a file first. Removed at exit.
class ScratchDir {
 public:
  ScratchDir() {
    const char* tmp = std::getenv("TMPDIR");
    const fs::path base = tmp && *tmp ? fs::path(tmp) : fs::is_directory("/dev/shm") ? fs::path("/dev/shm") : fs::path("/tmp");
    path_ = base / ("mvs2-fuzz-" + std::to_string(::getpid()));
    fs::create_directories(path_);
  }
  ~ScratchDir() {
    std::error_code ignored;
    fs::remove_all(path_, ignored);
  }
  // A fresh empty subfolder `name`.
  fs::path Fresh(const std::string& name) const {
    const fs::path dir = path_ / name;
    std::error_code ignored;
    fs::remove_all(dir, ignored);
    fs::create_directories(dir);
    return dir;
  }
  const fs::path& path() const { return path_; }

 private:
  fs::path path_;
};

const ScratchDir& Scratch() {
  static const ScratchDir dir;
  return dir;
}

// Plain writes, not WriteFileAtomic: an fsync per input would cost more than the reading.
void Put(const fs::path& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  MVS2_CHECK(out.good(), "fuzz: cannot write " << path.string());
}

// Three images of two cameras (one with distortion) sharing four points: small, but every cross-reference of
// the model is exercised, and __auto__ view selection has pairs to score.
colmap::Reconstruction TinyModel() {
  colmap::Reconstruction model;
  model.cameras[1] = Camera::Pinhole(32, 24, 30.0, 31.0, 16.0, 12.0);
  model.cameras[7] = Camera(CameraModelId::kSimpleRadial, 40, 30, {35.0, 20.0, 15.0, 0.01});
  const char* names[3] = {"a.png", "b.png", "sub/c.jpg"};
  const uint32_t camera_of[3] = {1, 1, 7};
  for (int i = 0; i < 3; ++i) {
    colmap::Image image;
    image.image_id = static_cast<uint32_t>(10 + i);
    image.name = names[i];
    image.camera_id = camera_of[i];
    image.pose = Pose::LookAt(Eigen::Vector3d(i - 1.0, 0.2 * i, -5.0), Eigen::Vector3d::Zero(), Eigen::Vector3d::UnitY());
    model.images.push_back(image);
  }
  for (uint64_t p = 0; p < 4; ++p) {
    colmap::Point3D point;
    point.point3D_id = 100 + p;
    point.xyz = Eigen::Vector3d(0.3 * p - 0.4, 0.1 * p, 0.2);
    point.rgb << static_cast<uint8_t>(40 * p), 200, static_cast<uint8_t>(255 - 30 * p);
    point.error = 0.5 + 0.1 * p;
    for (int i = 0; i < 3; ++i) {
      if (p == 3 && i == 2) continue;  // a track shorter than the others
      colmap::Image& image = model.images[i];
      colmap::Point2D xy;
      xy.xy = Eigen::Vector2d(3.0 + 5 * p, 4.0 + 3 * i);
      xy.point3D_id = point.point3D_id;
      point.track.push_back({image.image_id, static_cast<uint32_t>(image.points2D.size())});
      image.points2D.push_back(xy);
    }
    model.points3D.push_back(point);
  }
  model.images[1].points2D.push_back({});  // a 2D point without a 3D point
  model.Check("fuzz tiny model");
  return model;
}

const colmap::Reconstruction& Model() {
  static const colmap::Reconstruction model = TinyModel();
  return model;
}

// The tiny model's three files in a format, as WriteSparseModel writes them, by kSparseFiles index.
const std::vector<std::string>& ValidSparseFiles(colmap::ModelFormat format) {
  static std::vector<std::string> files[2];
  std::vector<std::string>& cached = files[format == colmap::ModelFormat::kBinary ? 0 : 1];
  if (cached.empty()) {
    const fs::path dir = Scratch().Fresh(format == colmap::ModelFormat::kBinary ? "valid_bin" : "valid_txt");
    colmap::WriteSparseModel(Model(), dir.string(), format);
    const char* ext = format == colmap::ModelFormat::kBinary ? ".bin" : ".txt";
    for (const char* name : kSparseFiles) cached.push_back(ReadFile((dir / (std::string(name) + ext)).string()));
  }
  return cached;
}

// First byte: which of the three files the rest replaces; the other two stay valid.
void RunSparseModel(const std::string& bytes, colmap::ModelFormat format) {
  if (bytes.empty()) return;
  const int which = static_cast<uint8_t>(bytes[0]) % 3;
  const std::vector<std::string>& valid = ValidSparseFiles(format);
  const fs::path dir = Scratch().Fresh("sparse");
  const char* ext = format == colmap::ModelFormat::kBinary ? ".bin" : ".txt";
  for (int k = 0; k < 3; ++k) {
    Put(dir / (std::string(kSparseFiles[k]) + ext), k == which ? bytes.substr(1) : valid[k]);
  }
  const colmap::Reconstruction model = colmap::ReadSparseModel(dir.string());
  colmap::ToViewSet(model);
  colmap::DepthRangeOptions depth_options;
  depth_options.min_num_points = 2;  // the tiny model's images see 3 or 4 points
  colmap::ComputeModelStats(model, depth_options);
}

void RunSparseBin(const std::string& bytes) { RunSparseModel(bytes, colmap::ModelFormat::kBinary); }
void RunSparseTxt(const std::string& bytes) { RunSparseModel(bytes, colmap::ModelFormat::kText); }

fs::path PutInput(const std::string& name, const std::string& bytes) {
  const fs::path path = Scratch().path() / name;
  Put(path, bytes);
  return path;
}

// A failure of either reader is the input's verdict; both always run.
void RunBoth(const std::function<void()>& first, const std::function<void()>& second) {
  std::string error;
  try {
    first();
  } catch (const Error& e) {
    error = e.what();
  }
  second();
  if (!error.empty()) throw Error(error);
}

// A map file is a depth or a normal map: the input is rejected when both readers reject it.
void RunDenseMap(const std::string& bytes) {
  const std::string path = PutInput("map.bin", bytes).string();
  try {
    colmap::ReadDepthMap(path);
    return;
  } catch (const Error&) {
  }
  colmap::ReadNormalMap(path);
}

void RunPatchMatchConfig(const std::string& bytes) {
  const std::string path = PutInput("patch-match.cfg", bytes).string();
  const std::vector<colmap::PatchMatchEntry> entries = colmap::ReadPatchMatchConfig(path);
  colmap::NeighborsFromPatchMatchConfig(Model(), entries, colmap::ViewSelectionOptions(), path);
}

void RunFusionConfig(const std::string& bytes) {
  colmap::ReadFusionConfig(PutInput("fusion.cfg", bytes).string());
}

void RunPly(const std::string& bytes) {
  const std::string path = PutInput("input.ply", bytes).string();
  RunBoth([&] { colmap::ReadPlyPoints(path); }, [&] { colmap::ReadPlyMesh(path); });
}

void RunFusedPly(const std::string& bytes) {
  const size_t split = bytes.find(kVisSeparator);
  const fs::path dir = Scratch().Fresh("fused");
  Put(dir / "fused.ply", bytes.substr(0, split));
  if (split != std::string::npos) Put(dir / "fused.ply.vis", bytes.substr(split + std::string(kVisSeparator).size()));
  colmap::ReadFusedPly((dir / "fused.ply").string());
}

void RunConsistencyGraph(const std::string& bytes) {
  const colmap::ConsistencyGraph graph = colmap::ReadConsistencyGraph(PutInput("graph.bin", bytes).string());
  for (int row = 0; row < std::min(graph.height(), 4); ++row) {
    for (int col = 0; col < std::min(graph.width(), 4); ++col) graph.ImagesAt(row, col);
  }
}

void RunImage(const std::string& bytes) {
  std::string why;
  colmap::JpegIsComplete(bytes, &why);
  colmap::PngIsComplete(bytes, &why);
  const std::string path = PutInput("image", bytes).string();
  RunBoth([&] { colmap::ReadImage(path); }, [&] { colmap::ReadMask(path); });
}

// ---------------------------------------------------------------------------------------------- seeds

std::string WrittenBy(const std::string& name, const std::function<void(const std::string&)>& write) {
  const fs::path dir = Scratch().Fresh("seed");
  const std::string path = (dir / name).string();
  write(path);
  return ReadFile(path);
}

std::vector<Seed> SparseSeeds(colmap::ModelFormat format) {
  std::vector<Seed> seeds;
  const std::vector<std::string>& valid = ValidSparseFiles(format);
  for (int k = 0; k < 3; ++k) seeds.push_back({kSparseFiles[k], std::string(1, static_cast<char>(k)) + valid[k]});
  return seeds;
}

DepthMap SeedDepthMap() {
  DepthMap map(5, 3);
  for (int row = 0; row < 3; ++row) {
    for (int col = 0; col < 5; ++col) map.at(row, col) = (row + col) % 4 == 0 ? 0.0f : 1.0f + 0.25f * col + row;
  }
  return map;
}

std::vector<FusedPoint> SeedFusedPoints() {
  std::vector<FusedPoint> points(3);
  for (size_t i = 0; i < points.size(); ++i) {
    points[i].xyz = Eigen::Vector3f(0.5f * i, -1.0f, 2.0f + i);
    points[i].normal = Eigen::Vector3f(0.0f, 0.6f, 0.8f);
    points[i].rgb << static_cast<uint8_t>(10 * i), 128, 255;
    for (uint32_t v = 0; v <= i; ++v) points[i].visibility.push_back(v);
  }
  return points;
}

RgbImage SeedImage() {
  RgbImage image(7, 5);
  for (int row = 0; row < 5; ++row) {
    for (int col = 0; col < 7; ++col) {
      for (int ch = 0; ch < 3; ++ch) image.at(row, col, ch) = static_cast<uint8_t>(37 * row + 19 * col + 80 * ch);
    }
  }
  return image;
}

// No writer of ours writes faces (meshes come from colmap poisson_mesher): these are hand-made, in the layout
// poisson_mesher uses (vertex colours, uchar/int face lists).
const char* kAsciiMesh =
    "ply\nformat ascii 1.0\ncomment a quad and a triangle\nelement vertex 5\nproperty float x\nproperty float y\n"
    "property float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nelement face 2\n"
    "property list uchar int vertex_indices\nend_header\n0 0 0 255 0 0\n1 0 0 0 255 0\n1 1 0 0 0 255\n"
    "0 1 0 9 9 9\n0.5 0.5 1 1 2 3\n4 0 1 2 3\n3 0 1 4\n";

std::string BinaryMesh(bool big_endian) {
  std::string header = std::string("ply\nformat ") + (big_endian ? "binary_big_endian" : "binary_little_endian") +
                       " 1.0\nelement vertex 3\nproperty double x\nproperty double y\nproperty double z\n"
                       "property float nx\nelement face 1\nproperty list uchar uint vertex_index\nend_header\n";
  auto put = [&](const void* value, size_t size) {
    const char* bytes = static_cast<const char*>(value);
    for (size_t k = 0; k < size; ++k) header.push_back(bytes[big_endian ? size - 1 - k : k]);
  };
  for (int v = 0; v < 3; ++v) {
    const double xyz[3] = {1.0 * v, 2.0 - v, 0.5};
    for (double c : xyz) put(&c, sizeof c);
    const float nx = 1.0f;
    put(&nx, sizeof nx);
  }
  header.push_back(3);
  for (uint32_t i = 0; i < 3; ++i) put(&i, sizeof i);
  return header;
}

}  // namespace

const std::vector<Target>& Targets() {
  static const std::vector<Target> targets = {
      {"sparse_bin", RunSparseBin, 4096,
       "COLMAP sparse model, binary: cameras.bin, images.bin or points3D.bin (first byte picks which), the other "
       "two valid; ReadSparseModel, ToViewSet, ComputeModelStats"},
      {"sparse_txt", RunSparseTxt, 4096,
       "COLMAP sparse model, text: cameras.txt, images.txt or points3D.txt (first byte picks which), the other "
       "two valid; ReadSparseModel, ToViewSet, ComputeModelStats"},
      {"dense_map", RunDenseMap, 2048, "depth and normal map .bin: ReadDepthMap, ReadNormalMap"},
      {"patch_match_cfg", RunPatchMatchConfig, 1024,
       "stereo/patch-match.cfg: ReadPatchMatchConfig, NeighborsFromPatchMatchConfig against a 3-image model"},
      {"fusion_cfg", RunFusionConfig, 1024, "stereo/fusion.cfg: ReadFusionConfig"},
      {"ply", RunPly, 4096, "any PLY (ascii, binary LE/BE, vertices and faces): ReadPlyPoints, ReadPlyMesh"},
      {"fused_ply", RunFusedPly, 4096,
       "fused.ply and fused.ply.vis (the input's part after a '\\n--vis--\\n' line): ReadFusedPly"},
      {"consistency_graph", RunConsistencyGraph, 2048, "stereo/consistency_graphs/*.bin: ReadConsistencyGraph"},
      {"image", RunImage, 16384,
       "images and masks (PNG, JPEG, TIFF, BMP, PPM, PGM by signature): ReadImage, ReadMask, JpegIsComplete, "
       "PngIsComplete"},
  };
  return targets;
}

const Target& FindTarget(const std::string& name) {
  for (const Target& target : Targets()) {
    if (name == target.name) return target;
  }
  MVS2_THROW("fuzz: no target '" << name << "'");
}

int RunFuzzInput(const char* target, const uint8_t* data, size_t size) {
  static const Target& found = FindTarget(target);
  try {
    found.run(std::string(reinterpret_cast<const char*>(data), size));
  } catch (const Error&) {
    // The reader rejected the input with a message: what it should do.
  }
  return 0;
}

std::vector<Seed> MakeSeeds(const std::string& target) {
  FindTarget(target);
  std::vector<Seed> seeds;
  if (target == "sparse_bin") return SparseSeeds(colmap::ModelFormat::kBinary);
  if (target == "sparse_txt") return SparseSeeds(colmap::ModelFormat::kText);
  if (target == "dense_map") {
    NormalMap normals(2, 3);
    for (int row = 0; row < 3; ++row) normals.at(row, 1, 2) = -1.0f;
    seeds.push_back({"depth", WrittenBy("d.bin", [](const std::string& p) { colmap::WriteDepthMap(p, SeedDepthMap()); })});
    seeds.push_back({"normal", WrittenBy("n.bin", [&](const std::string& p) { colmap::WriteNormalMap(p, normals); })});
  } else if (target == "patch_match_cfg") {
    using Entry = colmap::PatchMatchEntry;
    std::vector<Entry> entries(3);
    entries[0].ref_image = "a.png";
    entries[0].src_images = {"b.png", "sub/c.jpg"};
    entries[1].ref_image = "b.png";
    entries[1].kind = Entry::Kind::kAuto;
    entries[1].auto_count = 2;
    entries[2].ref_image = "sub/c.jpg";
    entries[2].kind = Entry::Kind::kAll;
    seeds.push_back({"mixed", WrittenBy("p.cfg", [&](const std::string& p) { colmap::WritePatchMatchConfig(p, entries); })});
  } else if (target == "fusion_cfg") {
    seeds.push_back({"three", WrittenBy("f.cfg", [](const std::string& p) {
                       colmap::WriteFusionConfig(p, {"a.png", "b.png", "sub/c.jpg"});
                     })});
  } else if (target == "ply") {
    seeds.push_back({"fused", WrittenBy("f.ply", [](const std::string& p) { colmap::WriteFusedPly(p, SeedFusedPoints()); })});
    seeds.push_back({"points3D", WrittenBy("m.ply", [](const std::string& p) { colmap::ExportPointsPly(Model(), p); })});
    seeds.push_back({"mesh_ascii", kAsciiMesh});
    seeds.push_back({"mesh_le", BinaryMesh(false)});
    seeds.push_back({"mesh_be", BinaryMesh(true)});
  } else if (target == "fused_ply") {
    const fs::path dir = Scratch().Fresh("seed");
    const std::string path = (dir / "fused.ply").string();
    colmap::WriteFusedPly(path, SeedFusedPoints());
    seeds.push_back({"with_vis", ReadFile(path) + kVisSeparator + ReadFile(path + ".vis")});
    seeds.push_back({"without_vis", ReadFile(path)});
  } else if (target == "consistency_graph") {
    colmap::ConsistencyGraph graph(4, 3);
    graph.Add(0, 1, {2});
    graph.Add(1, 0, {0, 2});
    graph.Add(2, 3, {1, 0, 5});
    seeds.push_back({"graph", WrittenBy("g.bin", [&](const std::string& p) { colmap::WriteConsistencyGraph(p, graph); })});
  } else if (target == "image") {
    Mask mask(6, 4);
    for (int row = 0; row < 4; ++row) mask.at(row, row) = 255;
    for (const char* ext : {"png", "jpg", "tiff", "bmp", "ppm", "pgm"}) {
      seeds.push_back({std::string("rgb.") + ext, WrittenBy(std::string("i.") + ext, [](const std::string& p) {
                         colmap::WriteImage(p, SeedImage());
                       })});
      seeds.push_back({std::string("mask.") + ext,
                       WrittenBy(std::string("m.") + ext, [&](const std::string& p) { colmap::WriteMask(p, mask); })});
    }
  }
  return seeds;
}

}  // namespace fuzz
}  // namespace mvs2
