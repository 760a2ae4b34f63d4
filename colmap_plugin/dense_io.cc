#include "colmap_plugin/dense_io.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <future>
#include <sstream>

#include "colmap_plugin/binary_io.h"
#include "colmap_plugin/image_codecs.h"
#include "core/error.h"
#include "core/file_io.h"

namespace fs = std::filesystem;

namespace mvs2 {
namespace colmap {

using internal::BinaryReader;
using internal::WriteBinary;

namespace {

std::string Trim(const std::string& s) {
  const size_t begin = s.find_first_not_of(" \t\r\n");
  if (begin == std::string::npos) return "";
  const size_t end = s.find_last_not_of(" \t\r\n");
  return s.substr(begin, end - begin + 1);
}

// Non-empty trimmed lines (COLMAP reads its .cfg files the same way).
std::vector<std::string> ReadLines(const std::string& path) {
  std::istringstream in(ReadFile(path));
  std::vector<std::string> lines;
  std::string line;
  while (std::getline(in, line)) {
    line = Trim(line);
    if (!line.empty()) lines.push_back(line);
  }
  return lines;
}

// Parses "W&H&C&" at the start of `data`; returns the header length.
size_t ParseMapHeader(const std::string& path, const std::string& data, int* width, int* height, int* channels) {
  size_t pos = 0;
  long long values[3];
  const char* names[] = {"width", "height", "channels"};
  for (int k = 0; k < 3; ++k) {
    const size_t begin = pos;
    while (pos < data.size() && pos - begin < 12 && std::isdigit(static_cast<unsigned char>(data[pos]))) ++pos;
    MVS2_CHECK(pos > begin && pos < data.size() && data[pos] == '&',
               path << ": not a COLMAP map file: the header must be W&H&C& (decimal), the " << names[k]
                    << " field at byte " << begin << " is not a number followed by '&'");
    values[k] = std::atoll(data.substr(begin, pos - begin).c_str());
    ++pos;
  }
  MVS2_CHECK(values[0] > 0 && values[1] > 0 && values[0] <= (1 << 20) && values[1] <= (1 << 20),
             path << ": map size " << values[0] << "x" << values[1] << " in the header is not valid");
  *width = static_cast<int>(values[0]);
  *height = static_cast<int>(values[1]);
  *channels = static_cast<int>(std::min<long long>(values[2], 1 << 20));
  return pos;
}

template <typename MapT>
MapT ReadMap(const std::string& path, const char* kind) {
  // The header is at most 3 x 12 digits and 3 '&'; the values are read straight into the map (maps are large
  // and fusion reads many of them).
  std::ifstream in(path, std::ios::binary);
  MVS2_CHECK(in.is_open(), path << ": cannot open the " << kind << " map");
  in.seekg(0, std::ios::end);
  const size_t file_size = static_cast<size_t>(in.tellg());
  in.seekg(0);
  std::string head(std::min<size_t>(file_size, 40), '\0');
  in.read(head.data(), static_cast<std::streamsize>(head.size()));
  MVS2_CHECK(in.good() || in.eof(), path << ": read failed");
  int width = 0, height = 0, channels = 0;
  const size_t header = ParseMapHeader(path, head, &width, &height, &channels);
  MVS2_CHECK(channels == MapT::kChannels, path << ": a " << kind << " map has " << MapT::kChannels
                                               << " channel(s), the header says " << channels);
  // The size against the file before anything is allocated: a header alone must not make us allocate what the
  // file does not hold (a 30-byte file claiming 65536 x 65536 asked for 16 GB). ParseMapHeader bounds the
  // dimensions by 2^20, so the product fits in 64 bits.
  const uint64_t expected = header + static_cast<uint64_t>(width) * height * channels * sizeof(float);
  MVS2_CHECK(file_size == expected, path << ": header says " << width << "x" << height << "x" << channels
                                         << ", which needs " << expected << " bytes, but the file has " << file_size
                                         << (file_size < expected ? " (truncated)" : ""));
  MapT map(width, height);
  in.clear();
  in.seekg(static_cast<std::streamoff>(header));
  in.read(reinterpret_cast<char*>(map.data().data()), static_cast<std::streamsize>(map.data().size() * sizeof(float)));
  MVS2_CHECK(static_cast<size_t>(in.gcount()) == map.data().size() * sizeof(float), path << ": read failed");
  for (size_t i = 0; i < map.data().size(); ++i) {
    if (!std::isfinite(map.data()[i])) {
      const size_t pixels = map.NumPixels();
      MVS2_THROW(path << ": value at row " << (i % pixels) / width << ", col " << (i % pixels) % width
                      << ", channel " << i / pixels << " is " << map.data()[i]);
    }
  }
  return map;
}

template <typename MapT>
void WriteMap(const std::string& path, const MapT& map, const char* kind) {
  MVS2_CHECK(!map.empty(), path << ": refusing to write an empty " << kind << " map");
  WriteFileAtomic(path, [&](std::ostream& out) {
    out << map.width() << "&" << map.height() << "&" << map.channels() << "&";
    out.write(reinterpret_cast<const char*>(map.data().data()),
              static_cast<std::streamsize>(map.data().size() * sizeof(float)));
  });
}

std::vector<std::string> SplitComma(const std::string& line) {
  std::vector<std::string> items;
  std::istringstream in(line);
  std::string item;
  while (std::getline(in, item, ',')) {
    item = Trim(item);
    if (!item.empty()) items.push_back(item);
  }
  return items;
}

struct PlyProperty {
  std::string type;
  std::string name;
  size_t offset = 0;
  size_t size = 0;
};

size_t PlyTypeSize(const std::string& path, const std::string& type) {
  if (type == "char" || type == "uchar" || type == "int8" || type == "uint8") return 1;
  if (type == "short" || type == "ushort" || type == "int16" || type == "uint16") return 2;
  if (type == "int" || type == "uint" || type == "int32" || type == "uint32" || type == "float" ||
      type == "float32")
    return 4;
  if (type == "double" || type == "float64") return 8;
  MVS2_THROW(path << ": unknown PLY property type '" << type << "'");
}

double PlyValue(const char* p, const std::string& type) {
  auto get = [p](auto v) {
    std::memcpy(&v, p, sizeof(v));
    return static_cast<double>(v);
  };
  if (type == "char" || type == "int8") return get(int8_t());
  if (type == "uchar" || type == "uint8") return get(uint8_t());
  if (type == "short" || type == "int16") return get(int16_t());
  if (type == "ushort" || type == "uint16") return get(uint16_t());
  if (type == "int" || type == "int32") return get(int32_t());
  if (type == "uint" || type == "uint32") return get(uint32_t());
  if (type == "float" || type == "float32") return get(float());
  return get(double());
}

}  // namespace

DepthMap ReadDepthMap(const std::string& path) { return ReadMap<DepthMap>(path, "depth"); }

NormalMap ReadNormalMap(const std::string& path) { return ReadMap<NormalMap>(path, "normal"); }

void WriteDepthMap(const std::string& path, const DepthMap& map) { WriteMap(path, map, "depth"); }

void WriteNormalMap(const std::string& path, const NormalMap& map) { WriteMap(path, map, "normal"); }

std::vector<PatchMatchEntry> ReadPatchMatchConfig(const std::string& path) {
  const std::vector<std::string> lines = ReadLines(path);
  std::vector<PatchMatchEntry> entries;
  for (size_t i = 0; i < lines.size(); ++i) {
    if (lines[i][0] == '#') continue;
    PatchMatchEntry entry;
    entry.ref_image = lines[i];
    MVS2_CHECK(i + 1 < lines.size(), path << ": reference image '" << entry.ref_image
                                          << "' has no line of source images after it");
    const std::string& sources = lines[++i];
    if (sources == "__all__") {
      entry.kind = PatchMatchEntry::Kind::kAll;
    } else if (sources.compare(0, 8, "__auto__") == 0) {
      entry.kind = PatchMatchEntry::Kind::kAuto;
      const std::vector<std::string> items = SplitComma(sources);
      MVS2_CHECK(items.size() == 2, path << ": reference image '" << entry.ref_image << "': expected '__auto__, N', "
                                         << "got '" << sources << "'");
      char* end = nullptr;
      const long n = std::strtol(items[1].c_str(), &end, 10);
      MVS2_CHECK(*end == '\0' && n > 0 && n < 100000, path << ": reference image '" << entry.ref_image
                                                           << "': __auto__ count '" << items[1]
                                                           << "' is not a positive integer");
      entry.auto_count = static_cast<int>(n);
    } else {
      entry.kind = PatchMatchEntry::Kind::kList;
      entry.src_images = SplitComma(sources);
      MVS2_CHECK(!entry.src_images.empty(),
                 path << ": reference image '" << entry.ref_image << "' has an empty source list");
    }
    entries.push_back(std::move(entry));
  }
  return entries;
}

void WritePatchMatchConfig(const std::string& path, const std::vector<PatchMatchEntry>& entries) {
  WriteFileAtomic(path, [&](std::ostream& out) {
    for (const PatchMatchEntry& entry : entries) {
      MVS2_CHECK(!entry.ref_image.empty(), path << ": an entry has an empty reference image name");
      out << entry.ref_image << "\n";
      switch (entry.kind) {
        case PatchMatchEntry::Kind::kAll:
          out << "__all__\n";
          break;
        case PatchMatchEntry::Kind::kAuto:
          MVS2_CHECK(entry.auto_count > 0, path << ": reference image '" << entry.ref_image << "': __auto__ count "
                                                << entry.auto_count << " must be positive");
          out << "__auto__, " << entry.auto_count << "\n";
          break;
        case PatchMatchEntry::Kind::kList:
          MVS2_CHECK(!entry.src_images.empty(),
                     path << ": reference image '" << entry.ref_image << "' has no source images");
          for (size_t i = 0; i < entry.src_images.size(); ++i) {
            MVS2_CHECK(entry.src_images[i].find(',') == std::string::npos,
                       path << ": source image name '" << entry.src_images[i] << "' contains a comma");
            out << (i ? ", " : "") << entry.src_images[i];
          }
          out << "\n";
          break;
      }
    }
  });
}

std::vector<std::string> ReadFusionConfig(const std::string& path) { return ReadLines(path); }

void WriteFusionConfig(const std::string& path, const std::vector<std::string>& image_names) {
  WriteFileAtomic(path, [&](std::ostream& out) {
    for (const std::string& name : image_names) {
      MVS2_CHECK(!name.empty() && name.find('\n') == std::string::npos,
                 path << ": image name '" << name << "' cannot be written");
      out << name << "\n";
    }
  });
}

void WriteFusedPly(const std::string& path, const PointCloud& points) {
  points.CheckConsistent();
  for (size_t i = 0; i < points.size(); ++i) {
    MVS2_CHECK(points.xyz[i].allFinite() && points.normal[i].allFinite(),
               path << ": point " << i << " is not finite: xyz [" << points.xyz[i].transpose() << "], normal ["
                    << points.normal[i].transpose() << "]");
  }
  // The same header bytes as COLMAP's WriteBinaryPlyPoints (util/ply.cc) with normals and colours. Records are
  // assembled in chunks and written with one call each: per-value stream writes dominate for millions of points.
  constexpr size_t kRecord = 6 * sizeof(float) + 3;
  constexpr size_t kChunk = 1 << 16;
  // The pair is committed as one (core/file_io.h AtomicFileSet): a kill leaves the old pair or the new one.
  AtomicFileSet files(FusedPlyJournalPath(path));
  auto write_visibility = [&] {
    files.Write(path + ".vis", [&](std::ostream& out) {
      WriteBinary<uint64_t>(out, points.size());
      std::vector<uint32_t> buffer;
      buffer.reserve(1 << 18);
      for (size_t i = 0; i < points.size(); ++i) {
        buffer.push_back(static_cast<uint32_t>(points.NumViews(i)));
        buffer.insert(buffer.end(), points.VisibilityBegin(i), points.VisibilityEnd(i));
        if (buffer.size() >= (1 << 18) || i + 1 == points.size()) {
          out.write(reinterpret_cast<const char*>(buffer.data()), static_cast<std::streamsize>(buffer.size() * 4));
          buffer.clear();
        }
      }
    });
  };
  // The two files are independent: .vis is written on a second thread meanwhile (each write ends with an fsync;
  // for a million points the two take a good part of a fast fusion's time).
  std::future<void> visibility = std::async(std::launch::async, write_visibility);
  try {
    files.Write(path, [&](std::ostream& out) {
      out << "ply\nformat binary_little_endian 1.0\nelement vertex " << points.size() << "\n"
          << "property float x\nproperty float y\nproperty float z\n"
          << "property float nx\nproperty float ny\nproperty float nz\n"
          << "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n";
      std::vector<char> buffer(std::min(points.size(), kChunk) * kRecord);
      for (size_t begin = 0; begin < points.size(); begin += kChunk) {
        const size_t end = std::min(points.size(), begin + kChunk);
        char* record = buffer.data();
        for (size_t i = begin; i < end; ++i, record += kRecord) {
          std::memcpy(record, points.xyz[i].data(), 3 * sizeof(float));
          std::memcpy(record + 3 * sizeof(float), points.normal[i].data(), 3 * sizeof(float));
          std::memcpy(record + 6 * sizeof(float), points.rgb[i].data(), 3);
        }
        out.write(buffer.data(), static_cast<std::streamsize>((end - begin) * kRecord));
      }
    });
  } catch (...) {
    try {
      visibility.get();  // it reads `points`: wait before unwinding
    } catch (...) {
    }
    throw;
  }
  visibility.get();
  files.Commit();
}

std::string FusedPlyJournalPath(const std::string& path) {
  const fs::path p(path);
  return (p.parent_path() / ("." + p.filename().string() + ".commit")).string();
}

void WriteFusedPly(const std::string& path, const std::vector<FusedPoint>& points) {
  WriteFusedPly(path, PointCloud::FromPoints(points));
}

std::vector<FusedPoint> ReadFusedPly(const std::string& path) {
  RecoverFileSet(FusedPlyJournalPath(path));  // a write of the pair that was interrupted is finished first
  const std::string data = ReadFile(path);
  size_t pos = 0;
  auto next_line = [&]() {
    const size_t end = data.find('\n', pos);
    MVS2_CHECK(end != std::string::npos, path << ": PLY header has no end_header line");
    std::string line = Trim(data.substr(pos, end - pos));
    pos = end + 1;
    return line;
  };
  MVS2_CHECK(next_line() == "ply", path << ": not a PLY file (first line is not 'ply')");
  uint64_t num_vertices = 0;
  bool in_vertex = false, seen_vertex = false;
  std::vector<PlyProperty> properties;
  size_t stride = 0;
  for (std::string line = next_line(); line != "end_header"; line = next_line()) {
    std::istringstream words(line);
    std::string keyword;
    words >> keyword;
    if (keyword == "format") {
      std::string format;
      words >> format;
      MVS2_CHECK(format == "binary_little_endian",
                 path << ": PLY format '" << format << "' is not supported (COLMAP writes binary_little_endian)");
    } else if (keyword == "element") {
      std::string name;
      uint64_t count = 0;
      words >> name >> count;
      MVS2_CHECK(!words.fail(), path << ": bad PLY element line '" << line << "'");
      in_vertex = name == "vertex";
      if (in_vertex) {
        seen_vertex = true;
        num_vertices = count;
      } else {
        MVS2_CHECK(count == 0, path << ": PLY element '" << name << "' (" << count << ") is not supported: a fused "
                                    << "point cloud has vertices only");
      }
    } else if (keyword == "property") {
      PlyProperty property;
      words >> property.type >> property.name;
      MVS2_CHECK(!words.fail() && property.type != "list",
                 path << ": PLY property '" << line << "' is not supported");
      if (!in_vertex) continue;
      property.size = PlyTypeSize(path, property.type);
      property.offset = stride;
      stride += property.size;
      properties.push_back(property);
    }
    // "comment" and "obj_info" lines are ignored.
  }
  MVS2_CHECK(seen_vertex, path << ": PLY file has no vertex element");
  auto find = [&](const char* name) -> const PlyProperty* {
    for (const PlyProperty& p : properties) {
      if (p.name == name) return &p;
    }
    return nullptr;
  };
  const char* xyz_names[] = {"x", "y", "z"};
  const char* normal_names[] = {"nx", "ny", "nz"};
  const char* rgb_names[] = {"red", "green", "blue"};
  const PlyProperty* xyz[3];
  const PlyProperty* normal[3];
  const PlyProperty* rgb[3];
  for (int k = 0; k < 3; ++k) {
    xyz[k] = find(xyz_names[k]);
    normal[k] = find(normal_names[k]);
    rgb[k] = find(rgb_names[k]);
    MVS2_CHECK(xyz[k] != nullptr, path << ": PLY vertex has no property " << xyz_names[k]);
  }
  const size_t body = data.size() - pos;
  // num_vertices <= body / stride first: the product alone can wrap around to the body's size.
  MVS2_CHECK(stride > 0 && num_vertices <= body / stride && body == num_vertices * stride,
             path << ": header announces " << num_vertices << " vertices of " << stride << " bytes, which needs "
                  << num_vertices * stride << " bytes after the header, but the file has " << body
                  << (body < num_vertices * stride ? " (truncated)" : ""));
  std::vector<FusedPoint> points(num_vertices);
  for (uint64_t i = 0; i < num_vertices; ++i) {
    const char* record = data.data() + pos + i * stride;
    FusedPoint& point = points[i];
    for (int k = 0; k < 3; ++k) {
      point.xyz[k] = static_cast<float>(PlyValue(record + xyz[k]->offset, xyz[k]->type));
      if (normal[k] != nullptr) point.normal[k] = static_cast<float>(PlyValue(record + normal[k]->offset, normal[k]->type));
      if (rgb[k] != nullptr) {
        // NaN survives the clamp, and casting it to an integer is undefined behaviour.
        const double value = PlyValue(record + rgb[k]->offset, rgb[k]->type);
        MVS2_CHECK(!std::isnan(value), path << ": vertex " << i << ": colour '" << rgb_names[k] << "' is NaN");
        point.rgb[k] = static_cast<uint8_t>(std::clamp(value, 0.0, 255.0));
      }
    }
    MVS2_CHECK(point.xyz.allFinite() && point.normal.allFinite(),
               path << ": vertex " << i << " is not finite: xyz [" << point.xyz.transpose() << "], normal ["
                    << point.normal.transpose() << "]");
  }
  const std::string vis_path = path + ".vis";
  if (fs::is_regular_file(vis_path)) {
    BinaryReader in(vis_path, ReadFile(vis_path));
    const uint64_t count = in.ReadCount("header", "number of points", 4);
    MVS2_CHECK(count == num_vertices, vis_path << ": has " << count << " points but " << path << " has "
                                               << num_vertices << ": the count does not match the data");
    for (uint64_t i = 0; i < count; ++i) {
      const std::string record = "point " + std::to_string(i);
      const uint64_t n = in.ReadCount<uint32_t>(record, "number of images", 4);
      points[i].visibility.resize(n);
      for (uint64_t k = 0; k < n; ++k) points[i].visibility[k] = in.Read<uint32_t>(record, "image index");
    }
    in.CheckEnd(count, "points");
  }
  return points;
}

std::string MapPath(const std::string& workspace, const std::string& image_name, MapKind kind,
                    const std::string& type) {
  MVS2_CHECK(type == "geometric" || type == "photometric",
             "map type must be geometric or photometric, got '" << type << "'");
  const char* folder = kind == MapKind::kDepth ? "depth_maps" : "normal_maps";
  return (fs::path(workspace) / "stereo" / folder / (image_name + "." + type + ".bin")).string();
}

std::vector<std::string> ListImages(const std::string& images_dir) {
  MVS2_CHECK(fs::is_directory(images_dir), images_dir << ": image folder does not exist");
  static const char* const kExtensions[] = {".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp", ".ppm", ".pgm"};
  std::vector<std::string> names;
  for (const fs::directory_entry& entry : fs::recursive_directory_iterator(images_dir)) {
    if (!entry.is_regular_file()) continue;
    std::string ext = entry.path().extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
    if (std::find(std::begin(kExtensions), std::end(kExtensions), ext) == std::end(kExtensions)) continue;
    const std::string name = fs::relative(entry.path(), images_dir).generic_string();
    if (name.find("/.") != std::string::npos || name[0] == '.') continue;  // hidden files, e.g. our temporaries
    names.push_back(name);
  }
  std::sort(names.begin(), names.end());
  return names;
}

RgbImage ReadImage(const std::string& path) { return ReadRgbImageFile(path); }

void WriteImage(const std::string& path, const RgbImage& image) { WriteRgbImageFile(path, image); }

Mask ReadMask(const std::string& path) {
  MVS2_CHECK(fs::is_regular_file(path), path << ": mask file does not exist");
  return ReadGreyImageFile(path);
}

void WriteMask(const std::string& path, const Mask& mask) { WriteGreyImageFile(path, mask); }

}  // namespace colmap
}  // namespace mvs2
