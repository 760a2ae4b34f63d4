#include "colmap_plugin/sparse_model.h"

#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <iomanip>
#include <limits>
#include <sstream>
#include <unordered_map>
#include <unordered_set>

#include "colmap_plugin/binary_io.h"
#include "core/error.h"
#include "core/file_io.h"

namespace fs = std::filesystem;

namespace mvs2 {
namespace colmap {

using internal::BinaryReader;
using internal::WriteBinary;

int Reconstruction::FindImage(uint32_t image_id) const {
  for (size_t i = 0; i < images.size(); ++i) {
    if (images[i].image_id == image_id) return static_cast<int>(i);
  }
  return -1;
}

int Reconstruction::FindImageByName(const std::string& name) const {
  for (size_t i = 0; i < images.size(); ++i) {
    if (images[i].name == name) return static_cast<int>(i);
  }
  return -1;
}

void Reconstruction::Check(const std::string& source) const {
  MVS2_CHECK(has_points2D || num_points2D.size() == images.size(),
             source << ": read without 2D points, but " << num_points2D.size() << " counts for " << images.size()
                    << " images");
  std::unordered_map<uint32_t, size_t> image_index;
  std::unordered_set<std::string> names;
  for (size_t i = 0; i < images.size(); ++i) {
    const Image& image = images[i];
    MVS2_CHECK(image_index.emplace(image.image_id, i).second,
               source << ": image_id " << image.image_id << " appears twice (images '" << images[image_index[image.image_id]].name
                      << "' and '" << image.name << "')");
    MVS2_CHECK(!image.name.empty(), source << ": image " << image.image_id << " has an empty name");
    MVS2_CHECK(names.insert(image.name).second,
               source << ": image name '" << image.name << "' appears twice (image " << image.image_id << ")");
    MVS2_CHECK(cameras.count(image.camera_id) == 1, source << ": image " << image.image_id << " ('" << image.name
                                                           << "') refers to camera " << image.camera_id
                                                           << ", which is not in the model");
  }
  std::unordered_map<uint64_t, size_t> point_index;
  for (size_t i = 0; i < points3D.size(); ++i) {
    const Point3D& point = points3D[i];
    MVS2_CHECK(point_index.emplace(point.point3D_id, i).second,
               source << ": point3D_id " << point.point3D_id << " appears twice");
    MVS2_CHECK(point.point3D_id != kInvalidPoint3DId,
               source << ": point3D_id " << point.point3D_id << " is the reserved 'no point' id");
    MVS2_CHECK(!point.track.empty(),
               source << ": point3D " << point.point3D_id << " has an empty track: no image references it");
    for (size_t k = 0; k < point.track.size(); ++k) {
      const TrackElement& element = point.track[k];
      const auto it = image_index.find(element.image_id);
      MVS2_CHECK(it != image_index.end(), source << ": point3D " << point.point3D_id << ", track element " << k
                                                 << ": image_id " << element.image_id << " is not in the model");
      const Image& image = images[it->second];
      const uint64_t num_image_points = has_points2D ? image.points2D.size() : num_points2D[it->second];
      MVS2_CHECK(element.point2D_idx < num_image_points,
                 source << ": point3D " << point.point3D_id << ", track element " << k << ": point2D_idx "
                        << element.point2D_idx << " is out of range for image " << image.image_id << " ('"
                        << image.name << "', " << num_image_points << " 2D points)");
      if (!has_points2D) continue;
      const uint64_t referenced = image.points2D[element.point2D_idx].point3D_id;
      MVS2_CHECK(referenced == point.point3D_id,
                 source << ": point3D " << point.point3D_id << ", track element " << k << ": image "
                        << image.image_id << " 2D point " << element.point2D_idx << " does not reference it (it "
                        << "references " << (referenced == kInvalidPoint3DId ? std::string("no point")
                                                                              : std::to_string(referenced))
                        << ")");
    }
  }
  for (const Image& image : images) {
    for (size_t k = 0; k < image.points2D.size(); ++k) {
      const uint64_t id = image.points2D[k].point3D_id;
      if (id == kInvalidPoint3DId) continue;
      MVS2_CHECK(point_index.count(id) == 1, source << ": image " << image.image_id << " ('" << image.name
                                                    << "'), 2D point " << k << ": point3D_id " << id
                                                    << " is not in points3D");
    }
  }
}

namespace {

// Image names become paths (WORKSPACE/images/NAME, stereo/depth_maps/NAME.*, masks): each must stay inside its
// folder, so a model from elsewhere cannot make us read or write outside the workspace.
void CheckImageName(const std::string& where, const std::string& name) {
  const std::string why = WhyNotARelativeName(name);
  MVS2_CHECK(why.empty(), where << ": the image name is not a path inside the images folder: " << why);
}

const char* const kModelFiles[] = {"cameras", "images", "points3D"};

bool HasAllFiles(const std::string& dir, const char* ext) {
  for (const char* name : kModelFiles) {
    if (!fs::is_regular_file(fs::path(dir) / (std::string(name) + ext))) return false;
  }
  return true;
}

bool HasModel(const std::string& dir) { return HasAllFiles(dir, ".bin") || HasAllFiles(dir, ".txt"); }

Camera MakeCamera(const std::string& where, int model_id, uint64_t width, uint64_t height,
                  std::vector<double> params) {
  MVS2_CHECK(width > 0 && height > 0 && width <= static_cast<uint64_t>(std::numeric_limits<int>::max()) &&
                 height <= static_cast<uint64_t>(std::numeric_limits<int>::max()),
             where << ": image size " << width << "x" << height << " is not valid");
  try {
    return Camera(static_cast<CameraModelId>(model_id), static_cast<int>(width), static_cast<int>(height),
                  std::move(params));
  } catch (const Error& e) {
    MVS2_THROW(where << ": " << e.what());
  }
}

Pose MakePose(const std::string& where, const Eigen::Vector4d& q, const Eigen::Vector3d& t) {
  try {
    Pose pose(q, t);
    // A quaternion that is already unit keeps the file's bits: renormalising would change the last digit and
    // a read-write round trip would no longer be exact.
    if (std::abs(q.norm() - 1.0) < 1e-12) pose.q = q;
    return pose;
  } catch (const Error& e) {
    MVS2_THROW(where << ": " << e.what());
  }
}

// ---------------------------------------------------------------------------------------------------------
// Binary.

std::map<uint32_t, Camera> ReadCamerasBinary(const std::string& path) {
  BinaryReader in(path, ReadFile(path));
  const uint64_t count = in.ReadCount("header", "number of cameras", 4 + 4 + 8 + 8);
  std::map<uint32_t, Camera> cameras;
  for (uint64_t i = 0; i < count; ++i) {
    const std::string record = "camera record " + std::to_string(i);
    const uint32_t camera_id = in.Read<uint32_t>(record, "camera_id");
    const std::string where = path + ": camera " + std::to_string(camera_id) + " (record " + std::to_string(i) + ")";
    const int32_t model_id = in.Read<int32_t>(record, "model_id");
    MVS2_CHECK(IsKnownCameraModelId(model_id),
               where << ": unknown camera model id " << model_id << " (this build knows 0-"
                     << CameraModels().size() - 1 << "; newer COLMAP models cannot be read)");
    const CameraModelInfo& info = CameraModelById(model_id);
    const uint64_t width = in.Read<uint64_t>(record, "width");
    const uint64_t height = in.Read<uint64_t>(record, "height");
    std::vector<double> params(info.param_names.size());
    for (size_t p = 0; p < params.size(); ++p) params[p] = in.ReadFinite(where, info.param_names[p]);
    MVS2_CHECK(cameras.count(camera_id) == 0, where << ": camera_id " << camera_id << " appears twice");
    cameras.emplace(camera_id, MakeCamera(where, model_id, width, height, std::move(params)));
  }
  in.CheckEnd(count, "cameras");
  return cameras;
}

// With `num_points2D` set, the 2D points are skipped and their count per image stored there.
std::vector<Image> ReadImagesBinary(const std::string& path, std::vector<uint64_t>* num_points2D = nullptr) {
  // Skipping the 2D points, the file is streamed, not held: they are most of its bytes.
  BinaryReader in = num_points2D != nullptr ? BinaryReader::Streaming(path) : BinaryReader(path, ReadFile(path));
  const uint64_t count = in.ReadCount("header", "number of images", 4 + 7 * 8 + 4 + 1 + 8);
  std::vector<Image> images;
  images.reserve(count);
  for (uint64_t i = 0; i < count; ++i) {
    std::string record = "image record " + std::to_string(i);
    Image image;
    image.image_id = in.Read<uint32_t>(record, "image_id");
    record = "image " + std::to_string(image.image_id) + " (record " + std::to_string(i) + ")";
    Eigen::Vector4d q;
    Eigen::Vector3d t;
    const char* qnames[] = {"qw", "qx", "qy", "qz"};
    const char* tnames[] = {"tx", "ty", "tz"};
    for (int k = 0; k < 4; ++k) q[k] = in.ReadFinite(record, qnames[k]);
    for (int k = 0; k < 3; ++k) t[k] = in.ReadFinite(record, tnames[k]);
    image.camera_id = in.Read<uint32_t>(record, "camera_id");
    image.name = in.ReadNulTerminated(record, "name");
    record += " '" + image.name + "'";
    CheckImageName(path + ": " + record, image.name);
    image.pose = MakePose(path + ": " + record, q, t);
    const uint64_t num_points = in.ReadCount(record, "num_points2D", 3 * 8);
    if (num_points2D != nullptr) {
      in.Skip(num_points * 3 * 8, record, "2D points");
      num_points2D->push_back(num_points);
      images.push_back(std::move(image));
      continue;
    }
    image.points2D.resize(num_points);
    for (uint64_t k = 0; k < num_points; ++k) {
      Point2D& point = image.points2D[k];
      const std::string where = record + ", 2D point " + std::to_string(k);
      point.xy.x() = in.ReadFinite(where, "x");
      point.xy.y() = in.ReadFinite(where, "y");
      point.point3D_id = in.Read<uint64_t>(where, "point3D_id");
    }
    images.push_back(std::move(image));
  }
  in.CheckEnd(count, "images");
  return images;
}

// `stream`: read through a window instead of holding the whole file next to the points it becomes.
std::vector<Point3D> ReadPoints3DBinary(const std::string& path, bool stream = false) {
  BinaryReader in = stream ? BinaryReader::Streaming(path) : BinaryReader(path, ReadFile(path));
  const uint64_t count = in.ReadCount("header", "number of points", 8 + 3 * 8 + 3 + 8 + 8);
  std::vector<Point3D> points;
  points.reserve(count);
  for (uint64_t i = 0; i < count; ++i) {
    std::string record = "point3D record " + std::to_string(i);
    Point3D point;
    point.point3D_id = in.Read<uint64_t>(record, "point3D_id");
    record = "point3D " + std::to_string(point.point3D_id) + " (record " + std::to_string(i) + ")";
    point.xyz.x() = in.ReadFinite(record, "x");
    point.xyz.y() = in.ReadFinite(record, "y");
    point.xyz.z() = in.ReadFinite(record, "z");
    point.rgb[0] = in.Read<uint8_t>(record, "r");
    point.rgb[1] = in.Read<uint8_t>(record, "g");
    point.rgb[2] = in.Read<uint8_t>(record, "b");
    point.error = in.Read<double>(record, "error");
    // COLMAP writes -1 for a point whose error was never computed; NaN is not allowed.
    MVS2_CHECK(!std::isnan(point.error), path << ": " << record << ": field error is " << point.error);
    const uint64_t track_length = in.ReadCount(record, "track_length", 4 + 4);
    point.track.resize(track_length);
    for (uint64_t k = 0; k < track_length; ++k) {
      const std::string where = record + ", track element " + std::to_string(k);
      point.track[k].image_id = in.Read<uint32_t>(where, "image_id");
      point.track[k].point2D_idx = in.Read<uint32_t>(where, "point2D_idx");
    }
    points.push_back(std::move(point));
  }
  in.CheckEnd(count, "points");
  return points;
}

void WriteCamerasBinary(const std::map<uint32_t, Camera>& cameras, const std::string& path, AtomicFileSet* files) {
  files->Write(path, [&](std::ostream& out) {
    WriteBinary<uint64_t>(out, cameras.size());
    for (const auto& [camera_id, camera] : cameras) {
      WriteBinary<uint32_t>(out, camera_id);
      WriteBinary<int32_t>(out, static_cast<int32_t>(camera.model()));
      WriteBinary<uint64_t>(out, static_cast<uint64_t>(camera.width()));
      WriteBinary<uint64_t>(out, static_cast<uint64_t>(camera.height()));
      for (double p : camera.params()) WriteBinary<double>(out, p);
    }
  });
}

void WriteImagesBinary(const std::vector<Image>& images, const std::string& path, AtomicFileSet* files) {
  files->Write(path, [&](std::ostream& out) {
    WriteBinary<uint64_t>(out, images.size());
    for (const Image& image : images) {
      WriteBinary<uint32_t>(out, image.image_id);
      for (int k = 0; k < 4; ++k) WriteBinary<double>(out, image.pose.q[k]);
      for (int k = 0; k < 3; ++k) WriteBinary<double>(out, image.pose.t[k]);
      WriteBinary<uint32_t>(out, image.camera_id);
      out.write(image.name.c_str(), static_cast<std::streamsize>(image.name.size() + 1));
      WriteBinary<uint64_t>(out, image.points2D.size());
      for (const Point2D& point : image.points2D) {
        WriteBinary<double>(out, point.xy.x());
        WriteBinary<double>(out, point.xy.y());
        WriteBinary<uint64_t>(out, point.point3D_id);
      }
    }
  });
}

void WritePoints3DBinary(const std::vector<Point3D>& points, const std::string& path, AtomicFileSet* files) {
  files->Write(path, [&](std::ostream& out) {
    WriteBinary<uint64_t>(out, points.size());
    for (const Point3D& point : points) {
      WriteBinary<uint64_t>(out, point.point3D_id);
      for (int k = 0; k < 3; ++k) WriteBinary<double>(out, point.xyz[k]);
      for (int k = 0; k < 3; ++k) WriteBinary<uint8_t>(out, point.rgb[k]);
      WriteBinary<double>(out, point.error);
      WriteBinary<uint64_t>(out, point.track.size());
      for (const TrackElement& element : point.track) {
        WriteBinary<uint32_t>(out, element.image_id);
        WriteBinary<uint32_t>(out, element.point2D_idx);
      }
    }
  });
}

// ---------------------------------------------------------------------------------------------------------
// Text.

std::string Trim(const std::string& s) {
  const size_t begin = s.find_first_not_of(" \t\r\n");
  if (begin == std::string::npos) return "";
  const size_t end = s.find_last_not_of(" \t\r\n");
  return s.substr(begin, end - begin + 1);
}

// The lines of a text model file with their 1-based numbers, and the "# Number of X: N" count when present.
struct TextFile {
  std::string path;
  std::vector<std::pair<int, std::string>> lines;  // (line number, trimmed text); comments removed
  std::vector<int> all_line_numbers;
  long long header_count = -1;
};

TextFile ReadTextModelFile(const std::string& path, const std::string& count_key, bool keep_empty) {
  TextFile file;
  file.path = path;
  std::istringstream in(ReadFile(path));
  std::string line;
  int number = 0;
  while (std::getline(in, line)) {
    ++number;
    line = Trim(line);
    if (!line.empty() && line[0] == '#') {
      const std::string key = "# " + count_key + ":";
      if (line.compare(0, key.size(), key) == 0) {
        const std::string value = Trim(line.substr(key.size()));
        char* end = nullptr;
        errno = 0;
        const long long n = std::strtoll(value.c_str(), &end, 10);
        // The comment may go on (", mean track length: ..."); only the leading integer counts.
        if (end != value.c_str() && errno == 0 && n >= 0) file.header_count = n;
      }
      continue;
    }
    if (line.empty() && !keep_empty) continue;
    file.lines.emplace_back(number, line);
  }
  return file;
}

std::vector<std::string> SplitWhitespace(const std::string& line) {
  std::vector<std::string> tokens;
  std::istringstream in(line);
  std::string token;
  while (in >> token) tokens.push_back(token);
  return tokens;
}

double ParseDouble(const std::string& where, const char* field, const std::string& token) {
  char* end = nullptr;
  errno = 0;
  const double value = std::strtod(token.c_str(), &end);
  MVS2_CHECK(end != token.c_str() && *end == '\0' && errno != ERANGE,
             where << ": field " << field << " is '" << token << "', not a number");
  MVS2_CHECK(std::isfinite(value), where << ": field " << field << " is " << token);
  return value;
}

// An unsigned integer no larger than max_value.
uint64_t ParseUnsigned(const std::string& where, const char* field, const std::string& token, uint64_t max_value) {
  char* end = nullptr;
  errno = 0;
  const unsigned long long value = std::strtoull(token.c_str(), &end, 10);
  MVS2_CHECK(end != token.c_str() && *end == '\0' && errno == 0 && token[0] != '-' && value <= max_value,
             where << ": field " << field << " is '" << token << "', not an integer in [0, " << max_value << "]");
  return value;
}

void CheckHeaderCount(const TextFile& file, size_t count, const char* what) {
  MVS2_CHECK(file.header_count < 0 || static_cast<size_t>(file.header_count) == count,
             file.path << ": the header announces " << file.header_count << " " << what << " but the file has "
                       << count << ": the count does not match the data");
}

std::map<uint32_t, Camera> ReadCamerasText(const std::string& path) {
  const TextFile file = ReadTextModelFile(path, "Number of cameras", false);
  std::map<uint32_t, Camera> cameras;
  for (const auto& [number, line] : file.lines) {
    const std::vector<std::string> tokens = SplitWhitespace(line);
    std::string where = path + ":" + std::to_string(number);
    MVS2_CHECK(tokens.size() >= 4, where << ": a camera line needs CAMERA_ID MODEL WIDTH HEIGHT PARAMS..., got '"
                                         << line << "'");
    const uint32_t camera_id =
        static_cast<uint32_t>(ParseUnsigned(where, "CAMERA_ID", tokens[0], std::numeric_limits<uint32_t>::max()));
    where += ": camera " + std::to_string(camera_id);
    const CameraModelInfo* info = nullptr;
    for (const CameraModelInfo& candidate : CameraModels()) {
      if (tokens[1] == candidate.name) info = &candidate;
    }
    MVS2_CHECK(info != nullptr, where << ": unknown camera model '" << tokens[1] << "' (this build knows "
                                      << "SIMPLE_PINHOLE to THIN_PRISM_FISHEYE, ids 0-" << CameraModels().size() - 1
                                      << ")");
    const uint64_t max_size = static_cast<uint64_t>(std::numeric_limits<int>::max());
    const uint64_t width = ParseUnsigned(where, "WIDTH", tokens[2], max_size);
    const uint64_t height = ParseUnsigned(where, "HEIGHT", tokens[3], max_size);
    MVS2_CHECK_EQ(tokens.size() - 4, info->param_names.size(),
                  where << ": model " << info->name << " takes " << info->param_names.size() << " parameters");
    std::vector<double> params;
    for (size_t p = 0; p < info->param_names.size(); ++p) {
      params.push_back(ParseDouble(where, info->param_names[p], tokens[4 + p]));
    }
    MVS2_CHECK(cameras.count(camera_id) == 0, where << ": camera_id " << camera_id << " appears twice");
    cameras.emplace(camera_id, MakeCamera(where, static_cast<int>(info->id), width, height, std::move(params)));
  }
  CheckHeaderCount(file, cameras.size(), "cameras");
  return cameras;
}

std::vector<Image> ReadImagesText(const std::string& path) {
  // Empty lines are kept: an image without 2D points has an empty second line.
  const TextFile file = ReadTextModelFile(path, "Number of images", true);
  std::vector<Image> images;
  size_t i = 0;
  while (i < file.lines.size()) {
    const auto& [number, line] = file.lines[i];
    if (line.empty()) {  // blank lines between images
      ++i;
      continue;
    }
    std::string where = path + ":" + std::to_string(number);
    const std::vector<std::string> tokens = SplitWhitespace(line);
    MVS2_CHECK(tokens.size() >= 10, where << ": an image line needs IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME, "
                                          << "got '" << line << "'");
    Image image;
    image.image_id =
        static_cast<uint32_t>(ParseUnsigned(where, "IMAGE_ID", tokens[0], std::numeric_limits<uint32_t>::max()));
    where += ": image " + std::to_string(image.image_id);
    Eigen::Vector4d q;
    Eigen::Vector3d t;
    const char* names[] = {"QW", "QX", "QY", "QZ", "TX", "TY", "TZ"};
    for (int k = 0; k < 4; ++k) q[k] = ParseDouble(where, names[k], tokens[1 + k]);
    for (int k = 0; k < 3; ++k) t[k] = ParseDouble(where, names[4 + k], tokens[5 + k]);
    image.camera_id =
        static_cast<uint32_t>(ParseUnsigned(where, "CAMERA_ID", tokens[8], std::numeric_limits<uint32_t>::max()));
    image.name = tokens[9];
    for (size_t k = 10; k < tokens.size(); ++k) image.name += " " + tokens[k];
    where += " '" + image.name + "'";
    CheckImageName(where, image.name);
    image.pose = MakePose(where, q, t);
    ++i;
    // The 2D points line; a file that ends right after the image line has none (COLMAP writes an empty line).
    if (i < file.lines.size()) {
      const auto& [points_number, points_line] = file.lines[i];
      const std::vector<std::string> values = SplitWhitespace(points_line);
      const std::string points_where = path + ":" + std::to_string(points_number) + ": image " +
                                       std::to_string(image.image_id) + " '" + image.name + "' 2D points";
      MVS2_CHECK(values.size() % 3 == 0, points_where << ": " << values.size() << " values is not a multiple of 3 "
                                                      << "(X Y POINT3D_ID per point)");
      image.points2D.resize(values.size() / 3);
      for (size_t k = 0; k < image.points2D.size(); ++k) {
        const std::string point_where = points_where + ", point " + std::to_string(k);
        Point2D& point = image.points2D[k];
        point.xy.x() = ParseDouble(point_where, "X", values[3 * k]);
        point.xy.y() = ParseDouble(point_where, "Y", values[3 * k + 1]);
        const std::string& id = values[3 * k + 2];
        point.point3D_id = id == "-1" ? kInvalidPoint3DId
                                      : ParseUnsigned(point_where, "POINT3D_ID", id, kInvalidPoint3DId - 1);
      }
      ++i;
    }
    images.push_back(std::move(image));
  }
  CheckHeaderCount(file, images.size(), "images");
  return images;
}

std::vector<Point3D> ReadPoints3DText(const std::string& path) {
  const TextFile file = ReadTextModelFile(path, "Number of points", false);
  std::vector<Point3D> points;
  points.reserve(file.lines.size());
  for (const auto& [number, line] : file.lines) {
    std::string where = path + ":" + std::to_string(number);
    const std::vector<std::string> tokens = SplitWhitespace(line);
    MVS2_CHECK(tokens.size() >= 8 && (tokens.size() - 8) % 2 == 0,
               where << ": a point line needs POINT3D_ID X Y Z R G B ERROR and (IMAGE_ID POINT2D_IDX) pairs, got "
                     << tokens.size() << " values");
    Point3D point;
    point.point3D_id = ParseUnsigned(where, "POINT3D_ID", tokens[0], kInvalidPoint3DId - 1);
    where += ": point3D " + std::to_string(point.point3D_id);
    point.xyz.x() = ParseDouble(where, "X", tokens[1]);
    point.xyz.y() = ParseDouble(where, "Y", tokens[2]);
    point.xyz.z() = ParseDouble(where, "Z", tokens[3]);
    const char* rgb_names[] = {"R", "G", "B"};
    for (int k = 0; k < 3; ++k) {
      point.rgb[k] = static_cast<uint8_t>(ParseUnsigned(where, rgb_names[k], tokens[4 + k], 255));
    }
    point.error = ParseDouble(where, "ERROR", tokens[7]);
    point.track.resize((tokens.size() - 8) / 2);
    for (size_t k = 0; k < point.track.size(); ++k) {
      const std::string element_where = where + ", track element " + std::to_string(k);
      point.track[k].image_id = static_cast<uint32_t>(
          ParseUnsigned(element_where, "IMAGE_ID", tokens[8 + 2 * k], std::numeric_limits<uint32_t>::max()));
      point.track[k].point2D_idx = static_cast<uint32_t>(
          ParseUnsigned(element_where, "POINT2D_IDX", tokens[9 + 2 * k], std::numeric_limits<uint32_t>::max()));
    }
    points.push_back(std::move(point));
  }
  CheckHeaderCount(file, points.size(), "points");
  return points;
}

// Enough digits that every double reads back bit for bit.
void SetFullPrecision(std::ostream& out) { out << std::setprecision(std::numeric_limits<double>::max_digits10); }

void WriteCamerasText(const std::map<uint32_t, Camera>& cameras, const std::string& path, AtomicFileSet* files) {
  files->Write(path, [&](std::ostream& out) {
    SetFullPrecision(out);
    out << "# Camera list with one line of data per camera:\n"
        << "#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n"
        << "# Number of cameras: " << cameras.size() << "\n";
    for (const auto& [camera_id, camera] : cameras) {
      out << camera_id << " " << camera.model_info().name << " " << camera.width() << " " << camera.height();
      for (double p : camera.params()) out << " " << p;
      out << "\n";
    }
  });
}

void WriteImagesText(const std::vector<Image>& images, const std::string& path, AtomicFileSet* files) {
  size_t observations = 0;
  for (const Image& image : images) {
    for (const Point2D& point : image.points2D) observations += point.HasPoint3D() ? 1 : 0;
  }
  files->Write(path, [&](std::ostream& out) {
    SetFullPrecision(out);
    out << "# Image list with two lines of data per image:\n"
        << "#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n"
        << "#   POINTS2D[] as (X, Y, POINT3D_ID)\n"
        << "# Number of images: " << images.size() << ", mean observations per image: "
        << (images.empty() ? 0.0 : static_cast<double>(observations) / images.size()) << "\n";
    for (const Image& image : images) {
      MVS2_CHECK(image.name.find_first_of(" \t\r\n") == std::string::npos,
                 path << ": image " << image.image_id << " name '" << image.name << "' contains white space, "
                      << "which the text format cannot hold (colmap reads the first word only); write binary");
      out << image.image_id;
      for (int k = 0; k < 4; ++k) out << " " << image.pose.q[k];
      for (int k = 0; k < 3; ++k) out << " " << image.pose.t[k];
      out << " " << image.camera_id << " " << image.name << "\n";
      for (size_t k = 0; k < image.points2D.size(); ++k) {
        const Point2D& point = image.points2D[k];
        out << (k ? " " : "") << point.xy.x() << " " << point.xy.y() << " ";
        if (point.HasPoint3D()) {
          out << point.point3D_id;
        } else {
          out << -1;
        }
      }
      out << "\n";
    }
  });
}

void WritePoints3DText(const std::vector<Point3D>& points, const std::string& path, AtomicFileSet* files) {
  size_t observations = 0;
  for (const Point3D& point : points) observations += point.track.size();
  files->Write(path, [&](std::ostream& out) {
    SetFullPrecision(out);
    out << "# 3D point list with one line of data per point:\n"
        << "#   POINT3D_ID, X, Y, Z, R, G, B, ERROR, TRACK[] as (IMAGE_ID, POINT2D_IDX)\n"
        << "# Number of points: " << points.size() << ", mean track length: "
        << (points.empty() ? 0.0 : static_cast<double>(observations) / points.size()) << "\n";
    for (const Point3D& point : points) {
      out << point.point3D_id << " " << point.xyz.x() << " " << point.xyz.y() << " " << point.xyz.z() << " "
          << static_cast<int>(point.rgb[0]) << " " << static_cast<int>(point.rgb[1]) << " "
          << static_cast<int>(point.rgb[2]) << " " << point.error;
      for (const TrackElement& element : point.track) out << " " << element.image_id << " " << element.point2D_idx;
      out << "\n";
    }
  });
}

}  // namespace

std::string ResolveSparseModelPath(const std::string& path) {
  MVS2_CHECK(fs::is_directory(path), path << ": sparse model folder does not exist");
  if (HasModel(path)) return path;
  const std::string sub = (fs::path(path) / "0").string();
  if (fs::is_directory(sub) && HasModel(sub)) return sub;
  std::ostringstream present;
  for (const std::string& dir : {path, sub}) {
    for (const char* ext : {".bin", ".txt"}) {
      for (const char* name : kModelFiles) {
        const fs::path file = fs::path(dir) / (std::string(name) + ext);
        if (fs::is_regular_file(file)) present << " " << file.string();
      }
    }
  }
  MVS2_THROW(path << ": no sparse model here or in " << sub << " (need cameras, images and points3D, all .bin or "
                  << "all .txt; found:" << (present.str().empty() ? " nothing" : present.str()) << ")");
}

Reconstruction ReadSparseModel(const std::string& path, const SparseModelReadOptions& options) {
  RecoverFileSet(ModelJournalPath(path));  // an interrupted WriteSparseModel is finished first
  const std::string dir = ResolveSparseModelPath(path);
  RecoverFileSet(ModelJournalPath(dir));
  const fs::path base(dir);
  Reconstruction model;
  model.has_points2D = options.points2D;
  if (HasAllFiles(dir, ".bin")) {
    model.cameras = ReadCamerasBinary((base / "cameras.bin").string());
    model.images = ReadImagesBinary((base / "images.bin").string(), options.points2D ? nullptr : &model.num_points2D);
    model.points3D = ReadPoints3DBinary((base / "points3D.bin").string(), !options.points2D);
  } else {
    model.cameras = ReadCamerasText((base / "cameras.txt").string());
    model.images = ReadImagesText((base / "images.txt").string());
    if (!options.points2D) {
      // Parsed (and so checked) line by line, then dropped: text models are small.
      for (Image& image : model.images) {
        model.num_points2D.push_back(image.points2D.size());
        std::vector<Point2D>().swap(image.points2D);
      }
    }
    model.points3D = ReadPoints3DText((base / "points3D.txt").string());
  }
  model.Check(dir);
  return model;
}

void WriteSparseModel(const Reconstruction& model, const std::string& path, ModelFormat format) {
  MVS2_CHECK(model.has_points2D, "model to write to " << path << " was read without its 2D points: it cannot be written");
  model.Check("model to write to " + path);
  CreateDirectories(path);
  const fs::path base(path);
  // The three files are committed as one (core/file_io.h AtomicFileSet): a kill leaves the old model or the new.
  AtomicFileSet files(ModelJournalPath(path));
  if (format == ModelFormat::kBinary) {
    WriteCamerasBinary(model.cameras, (base / "cameras.bin").string(), &files);
    WriteImagesBinary(model.images, (base / "images.bin").string(), &files);
    WritePoints3DBinary(model.points3D, (base / "points3D.bin").string(), &files);
  } else {
    WriteCamerasText(model.cameras, (base / "cameras.txt").string(), &files);
    WriteImagesText(model.images, (base / "images.txt").string(), &files);
    WritePoints3DText(model.points3D, (base / "points3D.txt").string(), &files);
  }
  files.Commit();
}

std::string ModelJournalPath(const std::string& dir) { return (fs::path(dir) / ".mvs2-model.commit").string(); }

ViewSet ToViewSet(const Reconstruction& model) {
  ViewSet views;
  for (const Image& image : model.images) {
    const auto camera = model.cameras.find(image.camera_id);
    MVS2_CHECK(camera != model.cameras.end(),
               "image '" << image.name << "' refers to camera " << image.camera_id << ", which is not in the model");
    View view;
    view.name = image.name;
    view.camera = camera->second;
    view.pose = image.pose;
    views.Add(std::move(view));
  }
  return views;
}

}  // namespace colmap
}  // namespace mvs2
