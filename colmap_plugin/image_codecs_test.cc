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

#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <gtest/gtest.h>
#include <png.h>
#include <zlib.h>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "colmap_plugin/dense_io.h"
#include "colmap_plugin/ply_io.h"
#include "colmap_plugin/testing.h"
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

// ------------------------------------------------------------------------------------------------ bounds

// The peak RSS growth (KB) while `f` runs, and its error: measured in a forked child, whose high-water mark
// starts at the resident size it inherits, so earlier tests' peaks do not hide the growth.
bool EndsWith(const std::string& s, const std::string& end) {
  return s.size() >= end.size() && s.compare(s.size() - end.size(), end.size(), end) == 0 &&
         s.find('\n') == std::string::npos;
}

struct Measured {
  long grew_kb = -1;
  std::string error;
};
Measured MeasureInChild(const std::function<void()>& f) {
  int fds[2];
  EXPECT_EQ(pipe(fds), 0);
  const pid_t pid = fork();
  if (pid == 0) {
    close(fds[0]);
    rusage before{}, after{};
    getrusage(RUSAGE_SELF, &before);
    const std::string error = ErrorOf(f);
    getrusage(RUSAGE_SELF, &after);
    const std::string out = std::to_string(after.ru_maxrss - before.ru_maxrss) + "\n" + error;
    if (write(fds[1], out.data(), out.size()) < 0) _exit(2);
    _exit(0);
  }
  close(fds[1]);
  std::string out;
  char buffer[4096];
  for (ssize_t n; (n = read(fds[0], buffer, sizeof(buffer))) > 0;) out.append(buffer, n);
  close(fds[0]);
  int status = 0;
  waitpid(pid, &status, 0);
  Measured m;
  const size_t eol = out.find('\n');
  if (eol == std::string::npos) {
    m.error = "(the child died, status " + std::to_string(status) + ")";
    return m;
  }
  m.grew_kb = std::stol(out.substr(0, eol));
  m.error = out.substr(eol + 1);
  return m;
}

std::string PngChunk(const std::string& type, const std::string& data) {
  std::string out;
  for (int k = 3; k >= 0; --k) out += static_cast<char>(data.size() >> (8 * k));
  const std::string body = type + data;
  out += body;
  const uint32_t crc = crc32(0, reinterpret_cast<const Bytef*>(body.data()), static_cast<uInt>(body.size()));
  for (int k = 3; k >= 0; --k) out += static_cast<char>(crc >> (8 * k));
  return out;
}

std::string Be32(uint32_t v) {
  return {static_cast<char>(v >> 24), static_cast<char>(v >> 16), static_cast<char>(v >> 8), static_cast<char>(v)};
}

// A well-formed PNG (valid CRCs, a real zlib stream) whose IHDR claims width x height 8-bit RGB and whose
// IDAT holds a few compressed zero rows: libpng accepts the header and only fails once the data runs out.
std::string LyingPng(uint32_t width, uint32_t height, int colour_type = 2) {
  std::string ihdr = Be32(width) + Be32(height);
  ihdr += static_cast<char>(8);
  ihdr += static_cast<char>(colour_type);
  ihdr += std::string(3, '\0');
  const std::string zeros(64, '\0');
  std::string idat(compressBound(zeros.size()), '\0');
  uLongf size = idat.size();
  compress2(reinterpret_cast<Bytef*>(idat.data()), &size, reinterpret_cast<const Bytef*>(zeros.data()), zeros.size(), 9);
  idat.resize(size);
  return std::string("\x89PNG\r\n\x1a\n", 8) + PngChunk("IHDR", ihdr) + PngChunk("IDAT", idat) + PngChunk("IEND", "");
}

// The first baseline SOF of a JPEG, patched to claim width x height.
std::string PatchJpegSize(std::string jpeg, int width, int height) {
  const size_t sof = jpeg.find("\xff\xc0");
  EXPECT_NE(sof, std::string::npos);
  jpeg[sof + 5] = static_cast<char>(height >> 8);
  jpeg[sof + 6] = static_cast<char>(height);
  jpeg[sof + 7] = static_cast<char>(width >> 8);
  jpeg[sof + 8] = static_cast<char>(width);
  return jpeg;
}

// Issue #17: a header is bounded by what the file's bytes can hold before anything is allocated.
TEST_F(ImageCodecs, HeadersClaimingMoreThanTheFileHoldsFailBeforeAllocating) {
  const std::string png = Path("lie.png");
  WriteBytes(png, LyingPng(30000, 30000));
  const std::string size = std::to_string(Bytes(png).size());
  const Measured rgb = MeasureInChild([&] { ReadRgbImageFile(png); });
  EXPECT_TRUE(EndsWith(rgb.error, png + ": cannot decode PNG: header says 30000x30000 (2.7 GB of pixels), more than a " +
                                      size + "-byte file can hold"))
      << rgb.error;
  EXPECT_GE(rgb.grew_kb, 0);
  EXPECT_LT(rgb.grew_kb, 8 * 1024) << "peak RSS grew by " << rgb.grew_kb << " KB";
  RecordProperty("png_peak_rss_growth_kb", std::to_string(rgb.grew_kb));
  // Masks go through the same path.
  const Measured mask = MeasureInChild([&] { ReadMask(png); });
  EXPECT_TRUE(EndsWith(mask.error, png + ": cannot decode PNG: header says 30000x30000 (900.0 MB of pixels), more "
                                             "than a " + size + "-byte file can hold"))
      << mask.error;
  EXPECT_LT(mask.grew_kb, 8 * 1024) << "peak RSS grew by " << mask.grew_kb << " KB";

  ASSERT_TRUE(cv::imwrite(Path("small.jpg"), Pattern(CV_8UC3)));
  const std::string jpg = Path("lie.jpg");
  WriteBytes(jpg, PatchJpegSize(Bytes(Path("small.jpg")), 30000, 30000));
  const Measured jpeg = MeasureInChild([&] { ReadRgbImageFile(jpg); });
  EXPECT_NE(jpeg.error.find(jpg + ": cannot decode JPEG: header says 30000x30000 (2.7 GB of pixels), more than a "),
            std::string::npos)
      << jpeg.error;
  EXPECT_LT(jpeg.grew_kb, 8 * 1024) << "peak RSS grew by " << jpeg.grew_kb << " KB";

  const std::string raw = Path("lie.tif");
  WriteBytes(raw, testing::HandWrittenTiff(30000, 30000, 1, std::string(16, '\0')));
  const Measured tiff = MeasureInChild([&] { ReadRgbImageFile(raw); });
  EXPECT_TRUE(EndsWith(tiff.error, raw + ": cannot decode TIFF: header says 30000x30000 (2.7 GB of pixels), more than "
                                             "a " + std::to_string(Bytes(raw).size()) + "-byte file can hold"))
      << tiff.error;
  EXPECT_LT(tiff.grew_kb, 8 * 1024) << "peak RSS grew by " << tiff.grew_kb << " KB";
  const std::string deflate = Path("lie_deflate.tif");
  WriteBytes(deflate, testing::HandWrittenTiff(30000, 30000, 8, std::string(16, '\0')));
  EXPECT_NE(ErrorOf([&] { ReadRgbImageFile(deflate); }).find(": cannot decode TIFF: header says 30000x30000"),
            std::string::npos);
  // The absolute limits stay, with one line naming the file.
  const std::string huge = Path("huge.tif");
  WriteBytes(huge, testing::HandWrittenTiff(60000, 60000, 1, std::string(16, '\0')));
  const std::string error = ErrorOf([&] { ReadRgbImageFile(huge); });
  EXPECT_NE(error.find(huge + ": cannot decode TIFF"), std::string::npos) << error;
  EXPECT_NE(error.find("60000x60000"), std::string::npos) << error;
  EXPECT_EQ(error.find('\n'), std::string::npos) << error;
}

// The bounds leave room for real files: flat images compress far better than photos, and a hand-made TIFF
// whose strip is all there decodes.
TEST_F(ImageCodecs, HighlyCompressedFilesWithinTheCodecsRatioStillDecode) {
  const cv::Mat black(1500, 2000, CV_8UC3, cv::Scalar(0, 0, 0));
  const cv::Mat white(1500, 2000, CV_8UC1, cv::Scalar(255));
  const std::vector<int> png9 = {cv::IMWRITE_PNG_COMPRESSION, 9};
  ASSERT_TRUE(cv::imwrite(Path("black.png"), black, png9));
  ASSERT_TRUE(cv::imwrite(Path("white.png"), white, png9));
  ASSERT_TRUE(cv::imwrite(Path("black.jpg"), black));
  ASSERT_TRUE(cv::imwrite(Path("white.jpg"), white));
  for (const char* name : {"black.png", "white.png", "black.jpg", "white.jpg"}) {
    const RgbImage image = ReadRgbImageFile(Path(name));
    EXPECT_EQ(image.width(), 2000) << name;
    EXPECT_EQ(image.height(), 1500) << name;
    const Mask mask = ReadGreyImageFile(Path(name));
    EXPECT_EQ(mask.width(), 2000) << name;
  }
  std::string strip(12, '\0');
  for (int i = 0; i < 12; ++i) strip[i] = static_cast<char>(20 * i);
  WriteBytes(Path("hand.tif"), testing::HandWrittenTiff(4, 3, 1, strip));
  const Mask mask = ReadGreyImageFile(Path("hand.tif"));
  ASSERT_EQ(mask.width(), 4);
  ASSERT_EQ(mask.height(), 3);
  EXPECT_EQ(mask.at(2, 3), 220);
}

// ProbeImage reads the size from the header, with the same bounds, for callers that decode with OpenCV.
TEST_F(ImageCodecs, ProbeGivesTheHeadersSizeAndTheSameErrors) {
  ASSERT_TRUE(cv::imwrite(Path("p.png"), Pattern(CV_8UC3)));
  ASSERT_TRUE(cv::imwrite(Path("p.jpg"), Pattern(CV_8UC1)));
  ASSERT_TRUE(cv::imwrite(Path("p.tif"), Pattern(CV_8UC3)));
  ASSERT_TRUE(cv::imwrite(Path("p.bmp"), Pattern(CV_8UC3)));
  ASSERT_TRUE(cv::imwrite(Path("p.ppm"), Pattern(CV_8UC3)));
  ASSERT_TRUE(cv::imwrite(Path("p.pgm"), Pattern(CV_8UC1)));
  for (const char* name : {"p.png", "p.jpg", "p.tif", "p.bmp", "p.ppm", "p.pgm"}) {
    const ImageHeader header = ProbeImageFile(Path(name));
    EXPECT_EQ(header.width, 37) << name;
    EXPECT_EQ(header.height, 23) << name;
    EXPECT_FALSE(header.format.empty()) << name;
  }
  WriteBytes(Path("lie.png"), LyingPng(30000, 30000));
  EXPECT_NE(ErrorOf([&] { ProbeImageFile(Path("lie.png")); }).find("cannot decode PNG: header says 30000x30000"),
            std::string::npos);
  WriteBytes(Path("huge.tif"), testing::HandWrittenTiff(60000, 60000, 1, std::string(16, '\0')));
  const std::string error = ErrorOf([&] { ProbeImage(Path("huge.tif"), Bytes(Path("huge.tif"))); });
  EXPECT_NE(error.find(Path("huge.tif") + ": cannot decode TIFF"), std::string::npos) << error;
  EXPECT_EQ(error.find('\n'), std::string::npos) << error;
  // Signatures we do not know are for the caller to decide (OpenCV reads more formats).
  EXPECT_TRUE(ProbeImage(Path("x.webp"), "RIFF\0\0\0\0WEBPVP8 ").format.empty());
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
