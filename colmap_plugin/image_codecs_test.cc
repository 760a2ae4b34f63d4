// The codecs against OpenCV's imgcodecs, the decoder `mvs2` used before (and mvs2-network still links).
#include "colmap_plugin/image_codecs.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <functional>
#include <iterator>
#include <cstring>
#include <fstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <png.h>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "colmap_plugin/dense_io.h"
#include "colmap_plugin/ply_io.h"
#include "core/error.h"
#include "core/file_io.h"
#include "tests/test_util.h"

namespace mvs2 {
namespace colmap {
namespace {

// A pattern with gradients, edges and all byte values, at an odd size (row padding, chroma subsampling).
cv::Mat Pattern(int type) {
  cv::Mat image(23, 37, type);
  const int channels = image.channels();
  const bool wide = image.depth() == CV_16U;
  for (int r = 0; r < image.rows; ++r) {
    for (int c = 0; c < image.cols; ++c) {
      for (int k = 0; k < channels; ++k) {
        const int v = (r * 11 + c * 7 + k * 85 + ((r / 4 + c / 5) % 2) * 100) % 256;
        if (wide) {
          image.ptr<uint16_t>(r)[c * channels + k] = static_cast<uint16_t>(v * 257 + (r * 31 + c) % 256);
        } else {
          image.ptr<uint8_t>(r)[c * channels + k] = static_cast<uint8_t>(v);
        }
      }
    }
  }
  return image;
}

// OpenCV's decoding as an RGB image (the reference).
RgbImage OpenCvRgb(const std::string& path) {
  const cv::Mat bgr = cv::imread(path, cv::IMREAD_COLOR | cv::IMREAD_IGNORE_ORIENTATION);
  EXPECT_FALSE(bgr.empty()) << path;
  RgbImage image(bgr.cols, bgr.rows);
  for (int r = 0; r < bgr.rows; ++r) {
    for (int c = 0; c < bgr.cols; ++c) {
      const cv::Vec3b p = bgr.at<cv::Vec3b>(r, c);
      for (int k = 0; k < 3; ++k) image.at(r, c, k) = p[2 - k];
    }
  }
  return image;
}

Mask OpenCvGrey(const std::string& path) {
  const cv::Mat grey = cv::imread(path, cv::IMREAD_GRAYSCALE | cv::IMREAD_IGNORE_ORIENTATION);
  EXPECT_FALSE(grey.empty()) << path;
  Mask mask(grey.cols, grey.rows);
  for (int r = 0; r < grey.rows; ++r) std::memcpy(&mask.at(r, 0), grey.ptr<uint8_t>(r), grey.cols);
  return mask;
}

template <int C>
double MeanAbsDifference(const Image8<C>& a, const Image8<C>& b) {
  EXPECT_EQ(a.width(), b.width());
  EXPECT_EQ(a.height(), b.height());
  if (a.data().size() != b.data().size()) return 1e9;
  double sum = 0;
  for (size_t i = 0; i < a.data().size(); ++i) sum += std::abs(int(a.data()[i]) - int(b.data()[i]));
  return sum / a.data().size();
}

std::string ErrorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "(no error)";
}

void WriteBytes(const std::string& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary);
  out << bytes;
}

std::string Bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

// A palette PNG with a tRNS chunk, written with libpng (OpenCV cannot write palettes).
void WritePalettePng(const std::string& path) {
  FILE* file = std::fopen(path.c_str(), "wb");
  ASSERT_NE(file, nullptr);
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
  png_infop info = png_create_info_struct(png);
  png_init_io(png, file);
  png_set_IHDR(png, info, 37, 23, 8, PNG_COLOR_TYPE_PALETTE, PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT,
               PNG_FILTER_TYPE_DEFAULT);
  std::vector<png_color> palette(200);
  for (int i = 0; i < 200; ++i) {
    palette[i] = {static_cast<png_byte>(i), static_cast<png_byte>(255 - i), static_cast<png_byte>(i * 7 % 256)};
  }
  png_set_PLTE(png, info, palette.data(), 200);
  std::vector<png_byte> alpha(16, 128);
  png_set_tRNS(png, info, alpha.data(), 16, nullptr);
  png_write_info(png, info);
  std::vector<png_byte> row(37);
  for (int r = 0; r < 23; ++r) {
    for (int c = 0; c < 37; ++c) row[c] = static_cast<png_byte>((r * 37 + c) % 200);
    png_write_row(png, row.data());
  }
  png_write_end(png, nullptr);
  png_destroy_write_struct(&png, &info);
  std::fclose(file);
}

class ImageCodecs : public ::testing::Test {
 protected:
  std::string Path(const std::string& name) const { return dir_ / name; }
  test::TempDir dir_;
};

TEST_F(ImageCodecs, DecodesOpenCvFilesToOpenCvPixels) {
  struct Case {
    const char* name;
    int type;
    std::vector<int> params;
  };
  const std::vector<Case> cases = {
      {"rgb.png", CV_8UC3, {}},
      {"grey.png", CV_8UC1, {}},
      {"rgba.png", CV_8UC4, {}},
      {"deep.png", CV_16UC3, {}},
      {"deep_grey.png", CV_16UC1, {}},
      {"colour.jpg", CV_8UC3, {cv::IMWRITE_JPEG_QUALITY, 90}},
      {"grey.jpg", CV_8UC1, {}},
      {"progressive.jpeg", CV_8UC3, {cv::IMWRITE_JPEG_PROGRESSIVE, 1}},
      {"rgb.tif", CV_8UC3, {}},
      {"grey.tiff", CV_8UC1, {}},
      {"rgb.bmp", CV_8UC3, {}},
      {"grey.bmp", CV_8UC1, {}},
      {"rgba.bmp", CV_8UC4, {}},
      {"rgb.ppm", CV_8UC3, {}},
      {"grey.pgm", CV_8UC1, {}},
      {"deep.ppm", CV_16UC3, {}},
  };
  for (const Case& c : cases) {
    const std::string path = Path(c.name);
    ASSERT_TRUE(cv::imwrite(path, Pattern(c.type), c.params)) << path;
    const RgbImage ours = ReadRgbImageFile(path);
    const RgbImage reference = OpenCvRgb(path);
    ASSERT_EQ(ours.width(), 37) << path;
    ASSERT_EQ(ours.height(), 23) << path;
    EXPECT_EQ(ours.data(), reference.data()) << path << ": mean difference " << MeanAbsDifference(ours, reference);
    const Mask grey = ReadGreyImageFile(path);
    EXPECT_EQ(grey.data(), OpenCvGrey(path).data()) << path << " as grey";
  }
  // The codec follows the signature, not the extension.
  ASSERT_TRUE(cv::imwrite(Path("really_a_jpeg.jpg"), Pattern(CV_8UC3)));
  std::filesystem::rename(Path("really_a_jpeg.jpg"), Path("really_a_jpeg.png"));
  EXPECT_EQ(ReadImage(Path("really_a_jpeg.png")).data(), OpenCvRgb(Path("really_a_jpeg.png")).data());
}

TEST_F(ImageCodecs, DecodesPalettePngsAsOpenCv) {
  WritePalettePng(Path("palette.png"));
  EXPECT_EQ(ReadImage(Path("palette.png")).data(), OpenCvRgb(Path("palette.png")).data());
  EXPECT_EQ(ReadMask(Path("palette.png")).data(), OpenCvGrey(Path("palette.png")).data());
  EXPECT_EQ(ReadImage(Path("palette.png")).at(0, 5, 1), 250);  // palette[5] = (5, 250, 35), alpha dropped
}

TEST_F(ImageCodecs, MaskOfAnRgbPngMatchesImreadGrayscale) {
  ASSERT_TRUE(cv::imwrite(Path("mask.png"), Pattern(CV_8UC3)));
  const Mask ours = ReadMask(Path("mask.png"));
  EXPECT_EQ(ours.data(), OpenCvGrey(Path("mask.png")).data());
  // Not a trivial conversion: a colour pixel's grey value differs from its channels.
  const cv::Vec3b bgr = Pattern(CV_8UC3).at<cv::Vec3b>(3, 4);
  EXPECT_NEAR(ours.at(3, 4), 0.114 * bgr[0] + 0.587 * bgr[1] + 0.299 * bgr[2], 1.0);
}

TEST_F(ImageCodecs, OurFilesDecodeWithOpenCv) {
  RgbImage image(37, 23);
  const cv::Mat pattern = Pattern(CV_8UC3);
  for (int r = 0; r < 23; ++r) {
    for (int c = 0; c < 37; ++c) {
      for (int k = 0; k < 3; ++k) image.at(r, c, k) = pattern.at<cv::Vec3b>(r, c)[k];
    }
  }
  for (const char* name : {"out.png", "out.tif", "out.TIFF", "out.bmp", "out.ppm"}) {
    WriteImage(Path(name), image);
    EXPECT_EQ(OpenCvRgb(Path(name)).data(), image.data()) << name;
    EXPECT_EQ(ReadImage(Path(name)).data(), image.data()) << name;
  }
  // JPEG is lossy: a smooth image loses about as much as with OpenCV's own encoder at the same quality.
  RgbImage smooth(64, 48);
  cv::Mat smooth_bgr(48, 64, CV_8UC3);
  for (int r = 0; r < 48; ++r) {
    for (int c = 0; c < 64; ++c) {
      const int rgb[3] = {r * 5, c * 3 + r, 255 - c * 2 - (r / 16) * 40};
      for (int k = 0; k < 3; ++k) {
        smooth.at(r, c, k) = static_cast<uint8_t>(rgb[k]);
        smooth_bgr.at<cv::Vec3b>(r, c)[2 - k] = static_cast<uint8_t>(rgb[k]);
      }
    }
  }
  ASSERT_TRUE(cv::imwrite(Path("opencv.jpg"), smooth_bgr, {cv::IMWRITE_JPEG_QUALITY, 95}));
  const double opencv_error = MeanAbsDifference(OpenCvRgb(Path("opencv.jpg")), smooth);
  for (const char* name : {"out.jpg", "out.JPEG"}) {
    WriteImage(Path(name), smooth);
    const double error = MeanAbsDifference(OpenCvRgb(Path(name)), smooth);
    EXPECT_LT(error, 1.5) << name;
    EXPECT_LE(error, opencv_error * 1.1 + 0.05) << name << " vs OpenCV's " << opencv_error;
    EXPECT_EQ(ReadImage(Path(name)).data(), OpenCvRgb(Path(name)).data()) << name;
  }
  WriteImage(Path("out.pgm"), image);
  EXPECT_EQ(ReadMask(Path("out.pgm")).data(), OpenCvGrey(Path("out.ppm")).data());

  Mask mask(37, 23);
  for (size_t i = 0; i < mask.data().size(); ++i) mask.data()[i] = static_cast<uint8_t>(i * 13 % 256);
  for (const char* name : {"mask.png", "mask.tif", "mask.bmp", "mask.pgm", "mask.ppm"}) {
    WriteMask(Path(name), mask);
    EXPECT_EQ(OpenCvGrey(Path(name)).data(), mask.data()) << name;
    EXPECT_EQ(ReadMask(Path(name)).data(), mask.data()) << name;
  }
  const cv::Mat png = cv::imread(Path("mask.png"), cv::IMREAD_UNCHANGED);
  EXPECT_EQ(png.channels(), 1);
  EXPECT_NE(ErrorOf([&] { WriteImage(Path("out.gif"), image); }).find("extension '.gif'"), std::string::npos);
  EXPECT_FALSE(std::filesystem::exists(Path("out.gif")));
}

TEST_F(ImageCodecs, CompletenessFollowsTheContainerStructure) {
  RgbImage image(40, 30);
  for (size_t i = 0; i < image.data().size(); ++i) image.data()[i] = static_cast<uint8_t>(i * 37 % 251);
  WriteRgbImageFile(Path("a.jpg"), image);
  WriteRgbImageFile(Path("a.png"), image);
  const std::string jpeg = ReadFile(Path("a.jpg")), png = ReadFile(Path("a.png"));
  std::string why;
  EXPECT_TRUE(JpegIsComplete(jpeg, &why)) << why;
  EXPECT_TRUE(JpegIsComplete(jpeg + "trailing data after EOI", &why)) << why;
  EXPECT_TRUE(PngIsComplete(png, &why)) << why;
  // Cut in the middle of the entropy-coded data or of the image data: truncated, with the byte count.
  EXPECT_FALSE(JpegIsComplete(jpeg.substr(0, jpeg.size() - 20), &why));
  EXPECT_NE(why.find("truncated: the file ends after " + std::to_string(jpeg.size() - 20) + " bytes"), std::string::npos)
      << why;
  EXPECT_FALSE(PngIsComplete(png.substr(0, png.size() - 12), &why));
  EXPECT_NE(why.find("before the PNG IEND chunk"), std::string::npos) << why;
  EXPECT_FALSE(JpegIsComplete(png, &why));
  EXPECT_NE(why.find("not a JPEG file"), std::string::npos) << why;
  EXPECT_FALSE(PngIsComplete(jpeg, &why));
  EXPECT_NE(why.find("not a PNG file"), std::string::npos) << why;
}

TEST_F(ImageCodecs, BadFilesGiveOneLineErrorsNamingTheFile) {
  ASSERT_TRUE(cv::imwrite(Path("full.png"), Pattern(CV_8UC3)));
  ASSERT_TRUE(cv::imwrite(Path("full.jpg"), Pattern(CV_8UC3)));
  ASSERT_TRUE(cv::imwrite(Path("full.tif"), Pattern(CV_8UC3)));
  ASSERT_TRUE(cv::imwrite(Path("full.bmp"), Pattern(CV_8UC3)));
  ASSERT_TRUE(cv::imwrite(Path("full.ppm"), Pattern(CV_8UC3)));
  struct Case {
    const char* name;
    std::string bytes;
    const char* expected;
  };
  auto half = [&](const char* name) {
    const std::string bytes = Bytes(Path(name));
    return bytes.substr(0, bytes.size() / 2);
  };
  const std::vector<Case> cases = {
      {"cut.png", half("full.png"), "cannot decode PNG (libpng: "},
      {"cut.jpg", half("full.jpg"), "cannot decode JPEG (libjpeg: Premature end of JPEG file)"},
      {"cut.tif", half("full.tif"), "cannot decode TIFF (libtiff: "},
      {"cut.bmp", half("full.bmp"), "cannot decode BMP (truncated pixel data"},
      {"cut.ppm", half("full.ppm"), "cannot decode PGM/PPM (truncated"},
      {"text.png", "hello, I am not an image\n", "cannot decode the image: no PNG, JPEG, TIFF, BMP or PGM/PPM signature"},
      {"ascii.pgm", "P2\n2 1\n255\n0 255\n", "P2 is not supported"},
  };
  for (const Case& c : cases) {
    WriteBytes(Path(c.name), c.bytes);
    const std::string error = ErrorOf([&] { ReadImage(Path(c.name)); });
    EXPECT_NE(error.find(Path(c.name) + ": "), std::string::npos) << error;
    EXPECT_NE(error.find(c.expected), std::string::npos) << error;
    EXPECT_EQ(error.find('\n'), std::string::npos) << error;
  }
  // An RLE-compressed BMP: the header of full.bmp with compression BI_RLE8 and 8 bits.
  std::string rle = Bytes(Path("full.bmp"));
  rle[28] = 8;
  rle[30] = 1;
  WriteBytes(Path("rle.bmp"), rle);
  EXPECT_NE(ErrorOf([&] { ReadImage(Path("rle.bmp")); }).find("compression BI_RLE8 is not supported"),
            std::string::npos);
  EXPECT_NE(ErrorOf([&] { ReadImage(Path("missing.png")); }).find("does not exist"), std::string::npos);
}

// ------------------------------------------------------------------------------------------------ PLY

class PlyPoints : public ::testing::Test {
 protected:
  std::string Path(const std::string& name) const { return dir_ / name; }
  test::TempDir dir_;
};

const char* kHeaderProperties =
    "element vertex 2\nproperty uchar red\nproperty double x\nproperty float y\nproperty short z\n"
    "property int32 extra\nelement face 2\nproperty list uchar int vertex_indices\nproperty float quality\n"
    "element edge 1\nproperty int vertex1\nproperty int vertex2\nend_header\n";

template <typename T>
void Put(std::string* out, T value, bool big_endian) {
  char bytes[sizeof(T)];
  std::memcpy(bytes, &value, sizeof(T));
  if (big_endian) std::reverse(bytes, bytes + sizeof(T));
  out->append(bytes, sizeof(T));
}

std::string BinaryPly(bool big_endian) {
  std::string out = std::string("ply\nformat ") + (big_endian ? "binary_big_endian" : "binary_little_endian") +
                    " 1.0\ncomment made by a test\n" + kHeaderProperties;
  for (int i = 0; i < 2; ++i) {
    Put<uint8_t>(&out, 200, big_endian);
    Put<double>(&out, 1.5 + i, big_endian);
    Put<float>(&out, -2.25f * (i + 1), big_endian);
    Put<int16_t>(&out, static_cast<int16_t>(-300 - i), big_endian);
    Put<int32_t>(&out, 123456, big_endian);
  }
  for (int f = 0; f < 2; ++f) {
    Put<uint8_t>(&out, static_cast<uint8_t>(3 + f), big_endian);
    for (int k = 0; k < 3 + f; ++k) Put<int32_t>(&out, k % 2, big_endian);
    Put<float>(&out, 0.5f, big_endian);
  }
  Put<int32_t>(&out, 0, big_endian);
  Put<int32_t>(&out, 1, big_endian);
  return out;
}

void ExpectTwoPoints(const std::vector<Eigen::Vector3f>& points, const std::string& what) {
  ASSERT_EQ(points.size(), 2u) << what;
  EXPECT_EQ(points[0], Eigen::Vector3f(1.5f, -2.25f, -300)) << what;
  EXPECT_EQ(points[1], Eigen::Vector3f(2.5f, -4.5f, -301)) << what;
}

TEST_F(PlyPoints, ReadsMeshesWithColoursAndPolygonsSplitIntoFans) {
  // The files above: a triangle and a quad (two triangles) over two vertices with red = 200.
  WriteBytes(Path("mesh.ply"), std::string("ply\nformat ascii 1.0\n") + kHeaderProperties +
                                   "200 1.5 -2.25 -300 123456\n200 2.5 -4.5 -301 7\n3 0 1 0 0.5\n4 0 1 0 1 0.5\n0 1\n");
  WriteBytes(Path("le.ply"), BinaryPly(false));
  WriteBytes(Path("be.ply"), BinaryPly(true));
  for (const char* name : {"mesh.ply", "le.ply", "be.ply"}) {
    const PlyMesh mesh = ReadPlyMesh(Path(name));
    ExpectTwoPoints(mesh.vertices, name);
    ASSERT_EQ(mesh.colors.size(), 2u) << name;
    EXPECT_EQ(mesh.colors[1][0], 200) << name;
    EXPECT_EQ(mesh.colors[1][1], 0) << name;  // no green property
    ASSERT_EQ(mesh.triangles.size(), 3u) << name;
    EXPECT_EQ(mesh.triangles[0], (std::array<uint32_t, 3>{0, 1, 0})) << name;
    EXPECT_EQ(mesh.triangles[2], (std::array<uint32_t, 3>{0, 0, 1})) << name;  // the quad's second half
  }
  // A face naming a vertex that does not exist is an error that names the file.
  WriteBytes(Path("bad_face.ply"), "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                                   "property float z\nelement face 1\nproperty list uchar int vertex_indices\n"
                                   "end_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n");
  const std::string error = ErrorOf([&] { ReadPlyMesh(Path("bad_face.ply")); });
  EXPECT_NE(error.find("bad_face.ply: face 0 names vertex 7, but the file has 3 vertices"), std::string::npos) << error;
  // Points without faces: no triangles.
  std::vector<FusedPoint> fused(2);
  WriteFusedPly(Path("points.ply"), fused);
  EXPECT_TRUE(ReadPlyMesh(Path("points.ply")).triangles.empty());
}

TEST_F(PlyPoints, ReadsAsciiAndBinaryWithExtraPropertiesAndFaces) {
  WriteBytes(Path("ascii.ply"), std::string("ply\r\nformat ascii 1.0\n") + kHeaderProperties +
                                    "200 1.5 -2.25 -300 123456\n200 2.5 -4.5 -301 7\n3 0 1 0 0.5\n4 0 1 0 1 0.5\n0 1\n");
  ExpectTwoPoints(ReadPlyPoints(Path("ascii.ply")), "ascii");
  WriteBytes(Path("le.ply"), BinaryPly(false));
  ExpectTwoPoints(ReadPlyPoints(Path("le.ply")), "binary_little_endian");
  WriteBytes(Path("be.ply"), BinaryPly(true));
  ExpectTwoPoints(ReadPlyPoints(Path("be.ply")), "binary_big_endian");
  // COLMAP's fused.ply.
  std::vector<FusedPoint> fused(3);
  for (int k = 0; k < 3; ++k) fused[k].xyz = Eigen::Vector3f(k, 2 * k, -3 * k);
  WriteFusedPly(Path("fused.ply"), fused);
  const std::vector<Eigen::Vector3f> points = ReadPlyPoints(Path("fused.ply"));
  ASSERT_EQ(points.size(), 3u);
  EXPECT_EQ(points[2], Eigen::Vector3f(2, 4, -6));
}

TEST_F(PlyPoints, ElementsWithoutPropertiesAreNotLoopedOver) {
  // Issue 17: an element of count 2^64 - 1 and no properties before the vertices made the reader loop for ever.
  for (const char* format : {"ascii", "binary_little_endian"}) {
    std::string bytes = std::string("ply\nformat ") + format +
                        " 1.0\nelement nothing 18446744073709551615\nelement vertex 1\nproperty float x\n"
                        "property float y\nproperty float z\nend_header\n";
    if (std::string(format) == "ascii") {
      bytes += "1 2 3\n";
    } else {
      const float xyz[3] = {1, 2, 3};
      bytes.append(reinterpret_cast<const char*>(xyz), sizeof(xyz));
    }
    WriteBytes(Path("nothing.ply"), bytes);
    const std::vector<Eigen::Vector3f> points = ReadPlyPoints(Path("nothing.ply"));
    ASSERT_EQ(points.size(), 1u) << format;
    EXPECT_EQ(points[0], Eigen::Vector3f(1, 2, 3)) << format;
  }
}

TEST_F(PlyPoints, BadFilesGiveOneLineErrors) {
  const std::string le = BinaryPly(false);
  const size_t header_end = le.find("end_header\n") + 11;
  struct Case {
    const char* name;
    std::string bytes;
    const char* expected;
  };
  const std::vector<Case> cases = {
      {"no_x.ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty float y\nproperty float z\nend_header\n1 2\n",
       "no vertex property 'x'"},
      {"no_vertex.ply", "ply\nformat ascii 1.0\nelement face 0\nproperty list uchar int vertex_indices\nend_header\n",
       "no vertex element"},
      {"cut_vertices.ply", le.substr(0, header_end + 20), "truncated data at element 'vertex' record 1"},
      {"cut_faces.ply", le.substr(0, le.size() - 12), "truncated data at element 'face' record 1"},
      {"cut_edges.ply", le.substr(0, le.size() - 4), "truncated data in element 'edge'"},
      {"cut_ascii.ply", "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\n"
                        "end_header\n1 2 3\n4 5\n", "truncated data at element 'vertex' record 1 property 'z'"},
      {"bad_ascii.ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\n"
                        "end_header\n1 2 abc\n", "bad value at element 'vertex' record 0 property 'z'"},
      {"no_end.ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n", "no end_header"},
      {"bad_type.ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty float16 x\nend_header\n", "bad PLY property"},
      {"bad_format.ply", "ply\nformat binary_middle_endian 1.0\nend_header\n", "binary_middle_endian"},
      {"text.ply", "hello\n", "is not a PLY file"},
      {"huge_count.ply", "ply\nformat ascii 1.0\nelement face 18446744073709551615\nproperty list uchar int vertex_indices\n"
                         "element vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n1 2 3\n",
       "header announces 18446744073709551615 records of element 'face', more than the file's"},
  };
  for (const Case& c : cases) {
    WriteBytes(Path(c.name), c.bytes);
    const std::string error = ErrorOf([&] { ReadPlyPoints(Path(c.name)); });
    EXPECT_NE(error.find(Path(c.name) + ": "), std::string::npos) << error;
    EXPECT_NE(error.find(c.expected), std::string::npos) << c.name << ": " << error;
    EXPECT_EQ(error.find('\n'), std::string::npos) << error;
  }
}

}  // namespace
}  // namespace colmap
}  // namespace mvs2
