#include "colmap_plugin/ply_io.h"

#include <algorithm>
#include <array>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <fstream>
#include <sstream>

#include "core/error.h"

namespace mvs2 {
namespace colmap {
namespace {

enum class PlyType { kInt8, kUint8, kInt16, kUint16, kInt32, kUint32, kFloat32, kFloat64 };

bool ParsePlyType(const std::string& name, PlyType* type) {
  static const struct {
    const char* names[2];
    PlyType type;
  } kTypes[] = {{{"char", "int8"}, PlyType::kInt8},       {{"uchar", "uint8"}, PlyType::kUint8},
                {{"short", "int16"}, PlyType::kInt16},    {{"ushort", "uint16"}, PlyType::kUint16},
                {{"int", "int32"}, PlyType::kInt32},      {{"uint", "uint32"}, PlyType::kUint32},
                {{"float", "float32"}, PlyType::kFloat32}, {{"double", "float64"}, PlyType::kFloat64}};
  for (const auto& t : kTypes) {
    if (name == t.names[0] || name == t.names[1]) {
      *type = t.type;
      return true;
    }
  }
  return false;
}

size_t SizeOf(PlyType type) {
  switch (type) {
    case PlyType::kInt8:
    case PlyType::kUint8:
      return 1;
    case PlyType::kInt16:
    case PlyType::kUint16:
      return 2;
    case PlyType::kInt32:
    case PlyType::kUint32:
    case PlyType::kFloat32:
      return 4;
    case PlyType::kFloat64:
      return 8;
  }
  return 0;
}

struct Property {
  std::string name;
  PlyType type = PlyType::kFloat32;
  bool is_list = false;
  PlyType count_type = PlyType::kUint8;  // for lists
};

struct Element {
  std::string name;
  uint64_t count = 0;
  std::vector<Property> properties;
};

enum class Format { kAscii, kBinaryLittle, kBinaryBig };

// Reads binary values, swapping bytes for big-endian files (this code runs on little-endian machines only).
class BinaryCursor {
 public:
  BinaryCursor(const std::string& data, size_t pos, bool big_endian)
      : data_(data), pos_(pos), big_endian_(big_endian) {}
  bool Read(PlyType type, double* value) {
    const size_t size = SizeOf(type);
    if (data_.size() - pos_ < size) return false;
    unsigned char bytes[8];
    std::memcpy(bytes, data_.data() + pos_, size);
    pos_ += size;
    if (big_endian_) {
      for (size_t i = 0; i < size / 2; ++i) std::swap(bytes[i], bytes[size - 1 - i]);
    }
    auto get = [&bytes](auto v) {
      std::memcpy(&v, bytes, sizeof(v));
      return static_cast<double>(v);
    };
    switch (type) {
      case PlyType::kInt8: *value = get(int8_t()); break;
      case PlyType::kUint8: *value = get(uint8_t()); break;
      case PlyType::kInt16: *value = get(int16_t()); break;
      case PlyType::kUint16: *value = get(uint16_t()); break;
      case PlyType::kInt32: *value = get(int32_t()); break;
      case PlyType::kUint32: *value = get(uint32_t()); break;
      case PlyType::kFloat32: *value = get(float()); break;
      case PlyType::kFloat64: *value = get(double()); break;
    }
    return true;
  }
  bool Skip(size_t bytes) {
    if (data_.size() - pos_ < bytes) return false;
    pos_ += bytes;
    return true;
  }

 private:
  const std::string& data_;
  size_t pos_;
  bool big_endian_;
};

// Whitespace-separated numbers of an ascii body. `data` is a std::string, so it ends with '\0'.
class AsciiCursor {
 public:
  AsciiCursor(const std::string& data, size_t pos) : p_(data.c_str() + pos) {}
  bool Read(PlyType type, double* value) {
    while (*p_ == ' ' || *p_ == '\t' || *p_ == '\r' || *p_ == '\n') ++p_;
    if (*p_ == '\0') return false;
    char* end = nullptr;
    errno = 0;
    if (type == PlyType::kFloat32 || type == PlyType::kFloat64) {
      *value = std::strtod(p_, &end);
    } else {
      *value = static_cast<double>(std::strtoll(p_, &end, 10));
    }
    if (end == p_ || (*end != '\0' && *end != ' ' && *end != '\t' && *end != '\r' && *end != '\n')) {
      bad_ = true;
      return false;
    }
    p_ = end;
    return true;
  }
  bool bad() const { return bad_; }

 private:
  const char* p_;
  bool bad_ = false;
};

// What the reader keeps of each property of `element`: 0, 1, 2 for x, y, z and 3, 4, 5 for red, green, blue of a
// vertex; 6 for a face's vertex_indices (or vertex_index) list; -1 for the others.
std::vector<int> RolesOf(const Element& element) {
  std::vector<int> roles(element.properties.size(), -1);
  for (size_t k = 0; k < roles.size(); ++k) {
    const Property& property = element.properties[k];
    if (element.name == "face") {
      if (property.is_list && (property.name == "vertex_indices" || property.name == "vertex_index")) roles[k] = 6;
      continue;
    }
    if (element.name != "vertex" || property.is_list) continue;
    static const char* kNames[] = {"x", "y", "z", "red", "green", "blue"};
    for (int r = 0; r < 6; ++r) {
      if (property.name == kNames[r]) roles[k] = r;
    }
  }
  return roles;
}

// Where the body's values go. `colors` and `triangles` may be null (not wanted).
struct Sink {
  std::vector<Eigen::Vector3f>* points = nullptr;
  std::vector<std::array<uint8_t, 3>>* colors = nullptr;
  std::vector<std::array<uint32_t, 3>>* triangles = nullptr;
  bool wants_faces() const { return triangles != nullptr; }
};

// Appends the fan triangulation of a polygon (its first vertex with each following edge). Indices come as doubles
// from any property type: one that is not an integer in [0, 2^32) is an error here, before the cast (which would
// be undefined behaviour); ReadPlyMesh checks them against the vertex count.
void AddPolygon(const std::string& path, uint64_t record, const std::vector<double>& polygon, Sink* sink) {
  for (size_t j = 0; j < polygon.size(); ++j) {
    const double index = polygon[j];
    MVS2_CHECK(index >= 0 && index <= std::numeric_limits<uint32_t>::max() && index == std::floor(index),
               path << ": face " << record << ": vertex index " << j << " is " << index << ", not a vertex index");
  }
  for (size_t j = 2; j < polygon.size(); ++j) {
    sink->triangles->push_back({static_cast<uint32_t>(polygon[0]), static_cast<uint32_t>(polygon[j - 1]),
                                static_cast<uint32_t>(polygon[j])});
  }
}

// Stores a value of vertex `record` with role 0-2 (x, y, z) or 3-5 (red, green, blue, clamped to [0, 255]). A NaN
// colour is an error: clamping leaves it NaN, and casting NaN to an integer is undefined behaviour.
void KeepVertexValue(const std::string& path, uint64_t record, const Property& property, int role, double value,
                     Sink* sink) {
  if (role < 3) {
    (*sink->points)[record][role] = static_cast<float>(value);
  } else if (sink->colors != nullptr) {
    MVS2_CHECK(!std::isnan(value), path << ": vertex " << record << ": colour '" << property.name << "' is NaN");
    (*sink->colors)[record][role - 3] = static_cast<uint8_t>(std::clamp(value, 0.0, 255.0));
  }
}

void ReadAsciiBody(const std::string& path, const std::vector<Element>& elements, AsciiCursor* cursor, Sink* sink) {
  std::vector<double> polygon;
  for (const Element& element : elements) {
    if (element.properties.empty()) continue;  // its records hold nothing: never loop on its count (issue 17)
    const bool vertex = element.name == "vertex";
    const bool face = element.name == "face" && sink->wants_faces();
    const std::vector<int> roles = RolesOf(element);
    if (vertex) {
      sink->points->resize(element.count);
      if (sink->colors != nullptr) sink->colors->assign(element.count, {0, 0, 0});
    }
    for (uint64_t i = 0; i < element.count; ++i) {
      auto fail = [&](const Property& property) {
        MVS2_THROW(path << ": " << (cursor->bad() ? "bad value" : "truncated data") << " at element '" << element.name
                        << "' record " << i << " property '" << property.name << "'");
      };
      for (size_t k = 0; k < element.properties.size(); ++k) {
        const Property& property = element.properties[k];
        double value = 0;
        if (property.is_list) {
          if (!cursor->Read(property.count_type, &value)) fail(property);
          if (!(value >= 0 && value < 1e9)) {
            MVS2_THROW(path << ": element '" << element.name << "' record " << i << ": list '" << property.name
                            << "' has a bad length " << value);
          }
          const uint64_t n = static_cast<uint64_t>(value);
          const bool keep = face && roles[k] == 6;
          polygon.clear();
          for (uint64_t j = 0; j < n; ++j) {
            if (!cursor->Read(property.type, &value)) fail(property);
            if (keep) polygon.push_back(value);
          }
          if (keep) AddPolygon(path, i, polygon, sink);
          continue;
        }
        if (!cursor->Read(property.type, &value)) fail(property);
        if (!vertex || roles[k] < 0) continue;
        KeepVertexValue(path, i, property, roles[k], value, sink);
      }
    }
  }
}

// Binary elements without lists have fixed-size records: they are skipped at once (faces of big meshes).
void ReadBinaryBody(const std::string& path, const std::vector<Element>& elements, BinaryCursor* cursor, Sink* sink) {
  std::vector<double> polygon;
  for (const Element& element : elements) {
    if (element.properties.empty()) continue;  // its records hold nothing
    const bool vertex = element.name == "vertex";
    const bool face = element.name == "face" && sink->wants_faces();
    bool fixed = true;
    size_t stride = 0;
    for (const Property& property : element.properties) {
      fixed = fixed && !property.is_list;
      stride += SizeOf(property.type);
    }
    if (fixed && !vertex) {
      MVS2_CHECK(element.count == 0 || (stride > 0 && element.count <= SIZE_MAX / stride &&
                                        cursor->Skip(element.count * stride)),
                 path << ": truncated data in element '" << element.name << "' (" << element.count << " records of "
                      << stride << " bytes)");
      continue;
    }
    const std::vector<int> roles = RolesOf(element);
    if (vertex) {
      sink->points->resize(element.count);
      if (sink->colors != nullptr) sink->colors->assign(element.count, {0, 0, 0});
    }
    for (uint64_t i = 0; i < element.count; ++i) {
      for (size_t k = 0; k < element.properties.size(); ++k) {
        const Property& property = element.properties[k];
        double value = 0;
        auto fail = [&]() {
          MVS2_THROW(path << ": truncated data at element '" << element.name << "' record " << i << " property '"
                          << property.name << "'");
        };
        if (property.is_list) {
          if (!cursor->Read(property.count_type, &value)) fail();
          if (!(value >= 0 && value < 1e9)) fail();
          const size_t n = static_cast<size_t>(value);
          if (!(face && roles[k] == 6)) {
            if (!cursor->Skip(n * SizeOf(property.type))) fail();
            continue;
          }
          polygon.clear();
          for (size_t j = 0; j < n; ++j) {
            if (!cursor->Read(property.type, &value)) fail();
            polygon.push_back(value);
          }
          AddPolygon(path, i, polygon, sink);
          continue;
        }
        if (!cursor->Read(property.type, &value)) fail();
        if (!vertex || roles[k] < 0) continue;
        KeepVertexValue(path, i, property, roles[k], value, sink);
      }
    }
  }
}

// Reads the file into `sink` (see ReadPlyPoints and ReadPlyMesh for what is checked).
void ReadPly(const std::string& path, Sink* sink) {
  std::ifstream file(path, std::ios::binary);
  MVS2_CHECK(file.is_open(), path << ": cannot open the PLY file: " << std::strerror(errno));
  std::ostringstream buffer;
  buffer << file.rdbuf();
  MVS2_CHECK(!file.bad(), path << ": read failed");
  const std::string data = buffer.str();
  MVS2_CHECK(data.compare(0, 4, "ply\n") == 0 || data.compare(0, 5, "ply\r\n") == 0,
             path << ": is not a PLY file (no 'ply' magic line)");

  size_t pos = 0;
  auto next_line = [&](std::string* line) {
    const size_t end = data.find('\n', pos);
    if (end == std::string::npos) return false;
    *line = data.substr(pos, end - pos);
    if (!line->empty() && line->back() == '\r') line->pop_back();
    pos = end + 1;
    return true;
  };
  std::string line;
  next_line(&line);  // "ply"
  bool has_format = false, ended = false;
  Format format = Format::kAscii;
  std::vector<Element> elements;
  while (next_line(&line)) {
    std::istringstream words(line);
    std::string keyword;
    words >> keyword;
    if (keyword == "end_header") {
      ended = true;
      break;
    }
    if (keyword.empty() || keyword == "comment" || keyword == "obj_info") continue;
    if (keyword == "format") {
      std::string name, version;
      words >> name >> version;
      if (name == "ascii") {
        format = Format::kAscii;
      } else if (name == "binary_little_endian") {
        format = Format::kBinaryLittle;
      } else if (name == "binary_big_endian") {
        format = Format::kBinaryBig;
      } else {
        MVS2_THROW(path << ": PLY format '" << name << "' is not ascii, binary_little_endian or binary_big_endian");
      }
      MVS2_CHECK(version == "1.0", path << ": PLY version '" << version << "' is not supported (1.0 only)");
      has_format = true;
    } else if (keyword == "element") {
      Element element;
      std::string extra;
      words >> element.name >> element.count;
      MVS2_CHECK(!words.fail() && !(words >> extra), path << ": bad PLY header line '" << line << "'");
      elements.push_back(element);
    } else if (keyword == "property") {
      MVS2_CHECK(!elements.empty(), path << ": PLY property before any element: '" << line << "'");
      Property property;
      std::string type;
      words >> type;
      if (type == "list") {
        std::string count_type;
        words >> count_type >> type;
        property.is_list = true;
        MVS2_CHECK(ParsePlyType(count_type, &property.count_type) && count_type.find("float") == std::string::npos &&
                       count_type != "double",
                   path << ": bad PLY list count type in '" << line << "'");
      }
      words >> property.name;
      MVS2_CHECK(!words.fail() && ParsePlyType(type, &property.type),
                 path << ": bad PLY property line '" << line << "'");
      elements.back().properties.push_back(property);
    } else {
      MVS2_THROW(path << ": unknown PLY header line '" << line << "'");
    }
  }
  MVS2_CHECK(ended, path << ": bad PLY header: no end_header line (truncated?)");
  MVS2_CHECK(has_format, path << ": bad PLY header: no format line");
  const Element* vertex = nullptr;
  for (const Element& element : elements) {
    if (element.name == "vertex") vertex = &element;
  }
  MVS2_CHECK(vertex != nullptr, path << ": is not a point cloud: the PLY file has no vertex element");
  for (const char* axis : {"x", "y", "z"}) {
    bool found = false;
    for (const Property& property : vertex->properties) found = found || (property.name == axis && !property.is_list);
    MVS2_CHECK(found, path << ": is not a point cloud: it has no vertex property '" << axis << "'");
  }
  // Every record of an element with properties takes at least a byte: a count beyond the bytes present is an
  // error before anything is allocated or looped over.
  for (const Element& element : elements) {
    MVS2_CHECK(element.properties.empty() || element.count <= data.size(),
               path << ": header announces " << element.count << " records of element '" << element.name
                    << "', more than the file's " << data.size() << " bytes");
  }

  if (format == Format::kAscii) {
    AsciiCursor cursor(data, pos);
    ReadAsciiBody(path, elements, &cursor, sink);
  } else {
    BinaryCursor cursor(data, pos, format == Format::kBinaryBig);
    ReadBinaryBody(path, elements, &cursor, sink);
  }
}

}  // namespace

std::vector<Eigen::Vector3f> ReadPlyPoints(const std::string& path) {
  std::vector<Eigen::Vector3f> points;
  Sink sink;
  sink.points = &points;
  ReadPly(path, &sink);
  return points;
}

PlyMesh ReadPlyMesh(const std::string& path) {
  PlyMesh mesh;
  Sink sink;
  sink.points = &mesh.vertices;
  sink.colors = &mesh.colors;
  sink.triangles = &mesh.triangles;
  ReadPly(path, &sink);
  for (size_t t = 0; t < mesh.triangles.size(); ++t) {
    for (const uint32_t v : mesh.triangles[t]) {
      MVS2_CHECK(v < mesh.vertices.size(), path << ": face " << t << " names vertex " << v << ", but the file has "
                                                << mesh.vertices.size() << " vertices");
    }
  }
  return mesh;
}

}  // namespace colmap
}  // namespace mvs2
