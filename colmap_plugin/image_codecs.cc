#include "colmap_plugin/image_codecs.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <csetjmp>
#include <cstdarg>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <ostream>

#include <jpeglib.h>
#include <jerror.h>
#include <png.h>
#include <tiffio.h>

#include "core/error.h"
#include "core/file_io.h"

namespace mvs2 {
namespace colmap {
namespace {

// Larger images are rejected before allocating: a corrupt header must not ask for terabytes.
constexpr long long kMaxDimension = 1 << 20;
constexpr long long kMaxPixels = 1LL << 30;

void CheckSize(const std::string& path, const char* format, long long width, long long height) {
  if (width > 0 && height > 0 && width <= kMaxDimension && height <= kMaxDimension && width * height <= kMaxPixels) {
    return;
  }
  MVS2_THROW(path << ": cannot decode " << format << " (image size " << width << "x" << height
                  << " is not valid: at most " << kMaxDimension << " pixels a side and " << kMaxPixels << " in all)");
}

// The decoders' own backstop, on the size the codec library itself parsed (the header checks of ProbeImage may
// not parse every file the library reads): at most `pixels_per_byte` pixels per byte of the file, plus slack.
// The ratios are the loosest a codec can reach (1-bit deflate PNG, arithmetic-coded JPEG), so no real file is
// refused; a few hundred bytes still cannot ask for gigabytes.
void CheckDecodeBound(const std::string& path, const char* format, long long width, long long height,
                      size_t file_bytes, double pixels_per_byte) {
  const double pixels = static_cast<double>(width) * static_cast<double>(height);
  MVS2_CHECK(pixels <= pixels_per_byte * static_cast<double>(file_bytes) + 65536.0,
             path << ": cannot decode " << format << ": header says " << width << "x" << height
                  << ", more than a " << file_bytes << "-byte file can hold");
}

// OpenCV's fixed-point grey weights (imgcodecs utils.cpp, icvCvt_BGR2Gray_8u_C3C1R), rounded.
inline uint8_t Grey(int r, int g, int b) { return static_cast<uint8_t>((b * 1868 + g * 9617 + r * 4899 + 8192) >> 14); }

// C = 3: RGB; C = 1: grey. `rgb` holds `count` RGB pixels (`stride` bytes apart, so RGBA works too).
template <int C>
void StoreRgbRow(const uint8_t* rgb, int stride, int count, uint8_t* out) {
  for (int i = 0; i < count; ++i, rgb += stride) {
    if (C == 3) {
      out[3 * i] = rgb[0];
      out[3 * i + 1] = rgb[1];
      out[3 * i + 2] = rgb[2];
    } else {
      out[i] = Grey(rgb[0], rgb[1], rgb[2]);
    }
  }
}

template <int C>
void StoreGreyRow(const uint8_t* grey, int count, uint8_t* out) {
  for (int i = 0; i < count; ++i) {
    for (int k = 0; k < C; ++k) out[C * i + k] = grey[i];
  }
}

std::string ReadWholeFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  MVS2_CHECK(in.is_open(), path << ": cannot open the image for reading: " << std::strerror(errno));
  in.seekg(0, std::ios::end);
  const std::streamoff size = in.tellg();
  MVS2_CHECK(size >= 0, path << ": cannot read the image");
  in.seekg(0);
  std::string data(static_cast<size_t>(size), '\0');
  in.read(data.data(), size);
  MVS2_CHECK(in.gcount() == size, path << ": read failed");
  return data;
}

// ---------------------------------------------------------------------------------------------------- PNG

struct PngState {
  const std::string* data = nullptr;
  size_t pos = 0;
  char message[256] = {0};
};

void PngError(png_structp png, png_const_charp message) {
  auto* state = static_cast<PngState*>(png_get_error_ptr(png));
  std::snprintf(state->message, sizeof(state->message), "%s", message);
  png_longjmp(png, 1);
}

void PngWarning(png_structp, png_const_charp) {}  // e.g. unknown sRGB profiles: the pixels are fine

void PngRead(png_structp png, png_bytep out, png_size_t length) {
  auto* state = static_cast<PngState*>(png_get_io_ptr(png));
  if (state->pos + length > state->data->size()) png_error(png, "unexpected end of file (truncated)");
  std::memcpy(out, state->data->data() + state->pos, length);
  state->pos += length;
}

// The transformations are OpenCV's (grfmt_png.cpp, PngDecoder::readData), so the pixels are the same.
template <int C>
void DecodePng(const std::string& path, const std::string& data, Image8<C>* image) {
  PngState state;
  state.data = &data;
  png_structp png = png_create_read_struct(PNG_LIBPNG_VER_STRING, &state, PngError, PngWarning);
  MVS2_CHECK(png != nullptr, path << ": cannot decode PNG (libpng: out of memory)");
  png_infop info = png_create_info_struct(png);
  struct Guard {
    png_structp* png;
    png_infop* info;
    ~Guard() { png_destroy_read_struct(png, info, nullptr); }
  } guard{&png, &info};
  MVS2_CHECK(info != nullptr, path << ": cannot decode PNG (libpng: out of memory)");
  std::vector<png_bytep> rows;
  if (setjmp(png_jmpbuf(png))) {
    MVS2_THROW(path << ": cannot decode PNG (libpng: " << state.message << ")");
  }
  png_set_read_fn(png, &state, PngRead);
  png_read_info(png, info);
  png_uint_32 width = 0, height = 0;
  int bit_depth = 0, color_type = 0;
  png_get_IHDR(png, info, &width, &height, &bit_depth, &color_type, nullptr, nullptr, nullptr);
  CheckSize(path, "PNG", width, height);
  CheckDecodeBound(path, "PNG", width, height, state.data->size(), 8 * 1032.0);  // 1-bit samples, deflate's 1032:1
  if (bit_depth == 16) png_set_strip_16(png);  // the top 8 bits, as OpenCV
  png_set_strip_alpha(png);
  if (color_type == PNG_COLOR_TYPE_PALETTE) png_set_palette_to_rgb(png);
  if ((color_type & PNG_COLOR_MASK_COLOR) == 0 && bit_depth < 8) png_set_expand_gray_1_2_4_to_8(png);
  if (C == 3 && (color_type & PNG_COLOR_MASK_COLOR) == 0) png_set_gray_to_rgb(png);
  if (C == 1) png_set_rgb_to_gray(png, 1, 0.299, 0.587);
  png_set_interlace_handling(png);
  png_read_update_info(png, info);
  if (png_get_rowbytes(png, info) != static_cast<size_t>(width) * C) png_error(png, "unexpected row layout");
  image->Resize(static_cast<int>(width), static_cast<int>(height));
  rows.resize(height);
  for (png_uint_32 r = 0; r < height; ++r) rows[r] = image->data().data() + static_cast<size_t>(r) * width * C;
  png_read_image(png, rows.data());
  png_read_end(png, nullptr);
}

void PngWrite(png_structp png, png_bytep data, png_size_t length) {
  static_cast<std::string*>(png_get_io_ptr(png))->append(reinterpret_cast<const char*>(data), length);
}

void PngFlush(png_structp) {}

std::string EncodePng(const std::string& path, const uint8_t* pixels, int width, int height, int channels) {
  PngState state;
  std::string out;
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, &state, PngError, PngWarning);
  MVS2_CHECK(png != nullptr, path << ": cannot encode PNG (libpng: out of memory)");
  png_infop info = png_create_info_struct(png);
  struct Guard {
    png_structp* png;
    png_infop* info;
    ~Guard() { png_destroy_write_struct(png, info); }
  } guard{&png, &info};
  MVS2_CHECK(info != nullptr, path << ": cannot encode PNG (libpng: out of memory)");
  std::vector<png_bytep> rows(height);
  if (setjmp(png_jmpbuf(png))) {
    MVS2_THROW(path << ": cannot encode PNG (libpng: " << state.message << ")");
  }
  png_set_write_fn(png, &out, PngWrite, PngFlush);
  png_set_IHDR(png, info, width, height, 8, channels == 3 ? PNG_COLOR_TYPE_RGB : PNG_COLOR_TYPE_GRAY,
               PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  png_set_compression_level(png, 3);
  png_write_info(png, info);
  for (int r = 0; r < height; ++r) rows[r] = const_cast<png_bytep>(pixels + static_cast<size_t>(r) * width * channels);
  png_write_image(png, rows.data());
  png_write_end(png, nullptr);
  return out;
}

// ---------------------------------------------------------------------------------------------------- JPEG

struct JpegError {
  jpeg_error_mgr manager;
  std::jmp_buf jump;
  char message[JMSG_LENGTH_MAX] = {0};
};

void JpegErrorExit(j_common_ptr cinfo) {
  auto* error = reinterpret_cast<JpegError*>(cinfo->err);
  cinfo->err->format_message(cinfo, error->message);
  std::longjmp(error->jump, 1);
}

// Warnings are ignored (as OpenCV does), except a premature end of the data: libjpeg would pad the image.
void JpegEmitMessage(j_common_ptr cinfo, int level) {
  if (level < 0 && cinfo->err->msg_code == JWRN_JPEG_EOF) JpegErrorExit(cinfo);
}

// Output colour spaces and the CMYK conversion are OpenCV's (grfmt_jpeg.cpp, JpegDecoder::readData).
template <int C>
void DecodeJpeg(const std::string& path, const std::string& data, Image8<C>* image) {
  jpeg_decompress_struct cinfo;
  JpegError error;
  cinfo.err = jpeg_std_error(&error.manager);
  error.manager.error_exit = JpegErrorExit;
  error.manager.emit_message = JpegEmitMessage;
  std::vector<uint8_t> row;
  jpeg_create_decompress(&cinfo);
  struct Guard {
    jpeg_decompress_struct* cinfo;
    ~Guard() { jpeg_destroy_decompress(cinfo); }
  } guard{&cinfo};
  if (setjmp(error.jump)) {
    MVS2_THROW(path << ": cannot decode JPEG (libjpeg: " << error.message << ")");
  }
  jpeg_mem_src(&cinfo, reinterpret_cast<const unsigned char*>(data.data()), static_cast<unsigned long>(data.size()));
  jpeg_read_header(&cinfo, TRUE);
  const bool cmyk = cinfo.num_components == 4;
  if (cmyk) {
    cinfo.out_color_space = JCS_CMYK;  // libjpeg turns YCCK into CMYK
  } else {
    cinfo.out_color_space = C == 3 ? JCS_RGB : JCS_GRAYSCALE;
  }
  CheckSize(path, "JPEG", cinfo.image_width, cinfo.image_height);
  CheckDecodeBound(path, "JPEG", cinfo.image_width, cinfo.image_height, data.size(), cinfo.arith_code ? 65536.0 : 2048.0);
  jpeg_start_decompress(&cinfo);
  const int width = static_cast<int>(cinfo.output_width);
  const int height = static_cast<int>(cinfo.output_height);
  if (cinfo.output_components != (cmyk ? 4 : C)) ERREXIT(&cinfo, JERR_BAD_IN_COLORSPACE);
  image->Resize(width, height);
  if (cmyk) row.resize(static_cast<size_t>(width) * 4);
  while (cinfo.output_scanline < cinfo.output_height) {
    uint8_t* out = image->data().data() + static_cast<size_t>(cinfo.output_scanline) * width * C;
    JSAMPROW target = cmyk ? row.data() : out;
    jpeg_read_scanlines(&cinfo, &target, 1);
    if (!cmyk) continue;
    for (int i = 0; i < width; ++i) {
      const int k = row[4 * i + 3];
      const int r = k - ((255 - row[4 * i]) * k >> 8);
      const int g = k - ((255 - row[4 * i + 1]) * k >> 8);
      const int b = k - ((255 - row[4 * i + 2]) * k >> 8);
      if (C == 3) {
        out[3 * i] = static_cast<uint8_t>(r);
        out[3 * i + 1] = static_cast<uint8_t>(g);
        out[3 * i + 2] = static_cast<uint8_t>(b);
      } else {
        out[i] = Grey(r, g, b);
      }
    }
  }
  jpeg_finish_decompress(&cinfo);
}

std::string EncodeJpeg(const std::string& path, const uint8_t* pixels, int width, int height, int channels) {
  jpeg_compress_struct cinfo;
  JpegError error;
  cinfo.err = jpeg_std_error(&error.manager);
  error.manager.error_exit = JpegErrorExit;
  unsigned char* buffer = nullptr;
  unsigned long size = 0;
  jpeg_create_compress(&cinfo);
  struct Guard {
    jpeg_compress_struct* cinfo;
    unsigned char** buffer;
    ~Guard() {
      jpeg_destroy_compress(cinfo);
      std::free(*buffer);
    }
  } guard{&cinfo, &buffer};
  if (setjmp(error.jump)) {
    MVS2_THROW(path << ": cannot encode JPEG (libjpeg: " << error.message << ")");
  }
  jpeg_mem_dest(&cinfo, &buffer, &size);
  cinfo.image_width = static_cast<JDIMENSION>(width);
  cinfo.image_height = static_cast<JDIMENSION>(height);
  cinfo.input_components = channels;
  cinfo.in_color_space = channels == 3 ? JCS_RGB : JCS_GRAYSCALE;
  jpeg_set_defaults(&cinfo);
  jpeg_set_quality(&cinfo, 95, TRUE);
  jpeg_start_compress(&cinfo, TRUE);
  while (cinfo.next_scanline < cinfo.image_height) {
    JSAMPROW row = const_cast<JSAMPROW>(pixels + static_cast<size_t>(cinfo.next_scanline) * width * channels);
    jpeg_write_scanlines(&cinfo, &row, 1);
  }
  jpeg_finish_compress(&cinfo);
  return std::string(reinterpret_cast<const char*>(buffer), size);
}

// ---------------------------------------------------------------------------------------------------- TIFF

// libtiff's messages go to the open call's handlers (not the process-wide ones that print to stderr).
int TiffHandler(TIFF*, void* user_data, const char* module, const char* format, va_list args) {
  auto* message = static_cast<std::string*>(user_data);
  if (message->empty()) {
    char buffer[512];
    std::vsnprintf(buffer, sizeof(buffer), format, args);
    *message = std::string(module ? module : "") + (module ? ": " : "") + buffer;
  }
  return 1;
}

int TiffIgnore(TIFF*, void*, const char*, const char*, va_list) { return 1; }

TIFF* OpenTiff(const std::string& path, const char* mode, std::string* message) {
  TIFFOpenOptions* options = TIFFOpenOptionsAlloc();
  TIFFOpenOptionsSetErrorHandlerExtR(options, TiffHandler, message);
  TIFFOpenOptionsSetWarningHandlerExtR(options, TiffIgnore, nullptr);
  TIFF* tif = TIFFOpenExt(path.c_str(), mode, options);
  TIFFOpenOptionsFree(options);
  return tif;
}

template <int C>
void DecodeTiff(const std::string& path, Image8<C>* image) {
  std::string message;
  TIFF* tif = OpenTiff(path, "rm", &message);
  MVS2_CHECK(tif != nullptr, path << ": cannot decode TIFF (libtiff: " << message << ")");
  struct Guard {
    TIFF* tif;
    ~Guard() { TIFFClose(tif); }
  } guard{tif};
  uint32_t width = 0, height = 0;
  TIFFGetField(tif, TIFFTAG_IMAGEWIDTH, &width);
  TIFFGetField(tif, TIFFTAG_IMAGELENGTH, &height);
  CheckSize(path, "TIFF", width, height);
  std::error_code size_error;
  const uintmax_t file_bytes = std::filesystem::file_size(path, size_error);
  CheckDecodeBound(path, "TIFF", width, height, size_error ? 0 : static_cast<size_t>(file_bytes), 65536.0);
  char reason[1024] = {0};
  MVS2_CHECK(TIFFRGBAImageOK(tif, reason), path << ": cannot decode TIFF (libtiff: " << reason << ")");
  std::vector<uint32_t> raster(static_cast<size_t>(width) * height);
  const bool ok = TIFFReadRGBAImageOriented(tif, width, height, raster.data(), ORIENTATION_TOPLEFT, 1) != 0;
  MVS2_CHECK(ok && message.empty(), path << ": cannot decode TIFF (libtiff: "
                                         << (message.empty() ? "cannot read the pixels" : message) << ")");
  image->Resize(static_cast<int>(width), static_cast<int>(height));
  uint8_t* out = image->data().data();
  for (size_t i = 0; i < raster.size(); ++i, out += C) {
    const uint32_t p = raster[i];
    const uint8_t rgb[3] = {static_cast<uint8_t>(TIFFGetR(p)), static_cast<uint8_t>(TIFFGetG(p)),
                            static_cast<uint8_t>(TIFFGetB(p))};
    StoreRgbRow<C>(rgb, 3, 1, out);
  }
}

void EncodeTiff(const std::string& path, const uint8_t* pixels, int width, int height, int channels) {
  std::string message;
  TIFF* tif = OpenTiff(path, "w", &message);
  MVS2_CHECK(tif != nullptr, path << ": cannot encode TIFF (libtiff: " << message << ")");
  bool ok = true;
  {
    struct Guard {
      TIFF* tif;
      ~Guard() { TIFFClose(tif); }
    } guard{tif};
    ok = TIFFSetField(tif, TIFFTAG_IMAGEWIDTH, static_cast<uint32_t>(width)) &&
         TIFFSetField(tif, TIFFTAG_IMAGELENGTH, static_cast<uint32_t>(height)) &&
         TIFFSetField(tif, TIFFTAG_SAMPLESPERPIXEL, static_cast<uint16_t>(channels)) &&
         TIFFSetField(tif, TIFFTAG_BITSPERSAMPLE, static_cast<uint16_t>(8)) &&
         TIFFSetField(tif, TIFFTAG_ORIENTATION, static_cast<uint16_t>(ORIENTATION_TOPLEFT)) &&
         TIFFSetField(tif, TIFFTAG_PLANARCONFIG, static_cast<uint16_t>(PLANARCONFIG_CONTIG)) &&
         TIFFSetField(tif, TIFFTAG_PHOTOMETRIC,
                      static_cast<uint16_t>(channels == 3 ? PHOTOMETRIC_RGB : PHOTOMETRIC_MINISBLACK)) &&
         TIFFSetField(tif, TIFFTAG_COMPRESSION, static_cast<uint16_t>(COMPRESSION_LZW)) &&
         TIFFSetField(tif, TIFFTAG_ROWSPERSTRIP, TIFFDefaultStripSize(tif, 0));
    std::vector<uint8_t> row(static_cast<size_t>(width) * channels);
    for (int r = 0; ok && r < height; ++r) {
      // TIFFWriteScanline may modify its buffer (compression): pass a copy.
      std::memcpy(row.data(), pixels + static_cast<size_t>(r) * width * channels, row.size());
      ok = TIFFWriteScanline(tif, row.data(), static_cast<uint32_t>(r), 0) >= 0;
    }
    ok = ok && TIFFFlush(tif) != 0;
  }
  MVS2_CHECK(ok && message.empty(),
             path << ": cannot encode TIFF (libtiff: " << (message.empty() ? "write failed" : message) << ")");
}

// ---------------------------------------------------------------------------------------------------- BMP

uint32_t Le32(const std::string& d, size_t pos) {
  return static_cast<uint32_t>(static_cast<uint8_t>(d[pos])) | static_cast<uint32_t>(static_cast<uint8_t>(d[pos + 1])) << 8 |
         static_cast<uint32_t>(static_cast<uint8_t>(d[pos + 2])) << 16 |
         static_cast<uint32_t>(static_cast<uint8_t>(d[pos + 3])) << 24;
}
uint16_t Le16(const std::string& d, size_t pos) {
  return static_cast<uint16_t>(static_cast<uint8_t>(d[pos]) | static_cast<uint8_t>(d[pos + 1]) << 8);
}

template <int C>
void DecodeBmp(const std::string& path, const std::string& data, Image8<C>* image) {
  auto fail = [&](const std::string& what) { MVS2_THROW(path << ": cannot decode BMP (" << what << ")"); };
  if (data.size() < 18) fail("truncated header");
  const uint32_t offset = Le32(data, 10);
  const uint32_t header_size = Le32(data, 14);
  if (header_size < 40) {
    fail("OS/2 BMP header of " + std::to_string(header_size) + " bytes is not supported");
  }
  if (data.size() < 14 + static_cast<size_t>(header_size)) fail("truncated header");
  const long long width = static_cast<int32_t>(Le32(data, 18));
  const long long signed_height = static_cast<int32_t>(Le32(data, 22));
  const int bpp = Le16(data, 28);
  const uint32_t compression = Le32(data, 30);
  const uint32_t colors_used = Le32(data, 46);
  const bool top_down = signed_height < 0;
  const long long height = top_down ? -signed_height : signed_height;
  if (compression != 0) {
    const char* names[] = {"BI_RGB", "BI_RLE8", "BI_RLE4", "BI_BITFIELDS", "BI_JPEG", "BI_PNG"};
    fail(std::string("compression ") + (compression < 6 ? names[compression] : std::to_string(compression).c_str()) +
         " is not supported, only uncompressed BI_RGB");
  }
  if (bpp != 8 && bpp != 24 && bpp != 32) {
    fail(std::to_string(bpp) + " bits per pixel is not supported, only 8-bit palette, 24 and 32-bit");
  }
  CheckSize(path, "BMP", width, height);
  uint8_t palette[256][3] = {{0}};  // BGR; indices past the palette are black, as in OpenCV
  if (bpp == 8) {
    const size_t count = colors_used == 0 ? 256 : std::min<uint32_t>(colors_used, 256);
    const size_t begin = 14 + header_size;
    if (data.size() < begin + 4 * count) fail("truncated palette");
    for (size_t i = 0; i < count; ++i) {
      for (int k = 0; k < 3; ++k) palette[i][k] = static_cast<uint8_t>(data[begin + 4 * i + k]);
    }
  }
  const size_t stride = ((static_cast<size_t>(width) * bpp + 31) / 32) * 4;
  if (offset > data.size() || data.size() - offset < stride * height) {
    fail("truncated pixel data: " + std::to_string(width) + "x" + std::to_string(height) + " needs " +
         std::to_string(stride * height) + " bytes after offset " + std::to_string(offset));
  }
  image->Resize(static_cast<int>(width), static_cast<int>(height));
  const int bytes = bpp / 8;
  for (long long r = 0; r < height; ++r) {
    const uint8_t* in =
        reinterpret_cast<const uint8_t*>(data.data()) + offset + stride * (top_down ? r : height - 1 - r);
    uint8_t* out = image->data().data() + static_cast<size_t>(r) * width * C;
    for (long long c = 0; c < width; ++c, out += C) {
      const uint8_t* bgr = bytes == 1 ? palette[in[c]] : in + c * bytes;
      const uint8_t rgb[3] = {bgr[2], bgr[1], bgr[0]};
      StoreRgbRow<C>(rgb, 3, 1, out);
    }
  }
}

std::string EncodeBmp(const uint8_t* pixels, int width, int height, int channels) {
  const int bpp = channels == 3 ? 24 : 8;
  const size_t stride = ((static_cast<size_t>(width) * bpp + 31) / 32) * 4;
  const uint32_t palette_bytes = channels == 3 ? 0 : 1024;
  const uint32_t offset = 14 + 40 + palette_bytes;
  const size_t file_size = offset + stride * height;
  std::string out(file_size, '\0');
  auto put32 = [&](size_t pos, uint32_t v) {
    for (int k = 0; k < 4; ++k) out[pos + k] = static_cast<char>(v >> (8 * k));
  };
  out[0] = 'B';
  out[1] = 'M';
  put32(2, static_cast<uint32_t>(file_size));
  put32(10, offset);
  put32(14, 40);
  put32(18, static_cast<uint32_t>(width));
  put32(22, static_cast<uint32_t>(height));  // bottom-up
  out[26] = 1;
  out[28] = static_cast<char>(bpp);
  put32(34, static_cast<uint32_t>(stride * height));
  if (channels == 1) {
    for (uint32_t i = 0; i < 256; ++i) put32(54 + 4 * i, i | i << 8 | i << 16);
  }
  for (int r = 0; r < height; ++r) {
    char* row = &out[offset + stride * (height - 1 - r)];
    const uint8_t* in = pixels + static_cast<size_t>(r) * width * channels;
    for (int c = 0; c < width; ++c) {
      if (channels == 1) {
        row[c] = static_cast<char>(in[c]);
      } else {
        row[3 * c] = static_cast<char>(in[3 * c + 2]);
        row[3 * c + 1] = static_cast<char>(in[3 * c + 1]);
        row[3 * c + 2] = static_cast<char>(in[3 * c]);
      }
    }
  }
  return out;
}

// ---------------------------------------------------------------------------------------------------- PGM/PPM

template <int C>
void DecodePnm(const std::string& path, const std::string& data, Image8<C>* image) {
  auto fail = [&](const std::string& what) { MVS2_THROW(path << ": cannot decode PGM/PPM (" << what << ")"); };
  const char kind = data.size() >= 2 ? data[1] : '?';
  if (kind != '5' && kind != '6') {
    fail(std::string("P") + kind + " is not supported, only binary P5 (PGM) and P6 (PPM)");
  }
  size_t pos = 2;
  long long values[3] = {0, 0, 0};
  const char* names[] = {"width", "height", "maxval"};
  for (int k = 0; k < 3; ++k) {
    while (pos < data.size()) {
      if (data[pos] == '#') {
        while (pos < data.size() && data[pos] != '\n') ++pos;
      } else if (std::isspace(static_cast<unsigned char>(data[pos]))) {
        ++pos;
      } else {
        break;
      }
    }
    const size_t begin = pos;
    while (pos < data.size() && pos - begin < 9 && std::isdigit(static_cast<unsigned char>(data[pos]))) ++pos;
    if (pos == begin) fail(std::string("the header's ") + names[k] + " is not a number");
    values[k] = std::atoll(data.substr(begin, pos - begin).c_str());
  }
  if (pos >= data.size() || !std::isspace(static_cast<unsigned char>(data[pos]))) fail("truncated header");
  ++pos;  // exactly one whitespace byte before the samples
  const long long width = values[0], height = values[1], maxval = values[2];
  if (maxval < 1 || maxval > 65535) fail("maxval " + std::to_string(maxval) + " is not in 1..65535");
  CheckSize(path, "PGM/PPM", width, height);
  const int channels = kind == '6' ? 3 : 1;
  const int bytes = maxval > 255 ? 2 : 1;
  const size_t needed = static_cast<size_t>(width) * height * channels * bytes;
  if (data.size() - pos < needed) {
    fail("truncated: " + std::to_string(width) + "x" + std::to_string(height) + " needs " + std::to_string(needed) +
         " bytes of samples, the file has " + std::to_string(data.size() - pos));
  }
  image->Resize(static_cast<int>(width), static_cast<int>(height));
  const uint8_t* in = reinterpret_cast<const uint8_t*>(data.data()) + pos;
  uint8_t* out = image->data().data();
  const size_t pixels = static_cast<size_t>(width) * height;
  for (size_t i = 0; i < pixels; ++i, out += C) {
    uint8_t v[3];
    for (int k = 0; k < channels; ++k) v[k] = in[(i * channels + k) * bytes];  // big-endian: the top 8 bits
    if (channels == 3) {
      StoreRgbRow<C>(v, 3, 1, out);
    } else {
      StoreGreyRow<C>(v, 1, out);
    }
  }
}

std::string EncodePnm(const uint8_t* pixels, int width, int height, int channels) {
  const std::string header =
      std::string(channels == 3 ? "P6" : "P5") + "\n" + std::to_string(width) + " " + std::to_string(height) + "\n255\n";
  return header + std::string(reinterpret_cast<const char*>(pixels), static_cast<size_t>(width) * height * channels);
}

// ---------------------------------------------------------------------------------------------------- bounds
//
// A header is checked against the bytes that follow it before anything is allocated: a codec cannot expand
// its data beyond a fixed ratio, so a file of N bytes holds at most about ratio * N bytes of samples, whatever
// its header says. The ratios are the codecs' worst cases, so every real file passes:
//   deflate (PNG, TIFF's deflate): a 258-byte match coded in 2 bits, 1032:1.
//   JPEG (Huffman): every 8x8 block of the component with the largest horizontal sampling factor costs at least
//     one bit (a DC code; AC bands may be skipped with end-of-band runs), and that component has at least one
//     block per 8x32 pixels, so at most 2048 pixels per byte. Arithmetic coding can code a flat block in a
//     fraction of a bit, so it gets a generous 65536 pixels per byte, which still bounds a 100-byte file.
//   TIFF: uncompressed 1:1, PackBits 64:1, LZW (12-bit codes of strings up to 4096 bytes) 4096:1, JPEG as
//     above, other codecs (CCITT, LZMA, ZSTD, ...) a generous 32768:1.
//   BMP BI_RGB and binary PGM/PPM: the raw samples must be present (the decoders check it exactly).

constexpr double kDeflateRatio = 1032;
constexpr double kJpegPixelsPerByte = 2048;
constexpr double kArithmeticJpegPixelsPerByte = 65536;
constexpr double kLzwRatio = 4096;
constexpr double kPackBitsRatio = 64;
constexpr double kOtherTiffRatio = 32768;
// Headers, tables and palettes that carry no samples.
constexpr double kSlackBytes = 4096;

std::string HumanBytes(double bytes) {
  char text[64];
  if (bytes >= 1e9) {
    std::snprintf(text, sizeof(text), "%.1f GB", bytes / 1e9);
  } else if (bytes >= 1e6) {
    std::snprintf(text, sizeof(text), "%.1f MB", bytes / 1e6);
  } else if (bytes >= 1e3) {
    std::snprintf(text, sizeof(text), "%.1f KB", bytes / 1e3);
  } else {
    std::snprintf(text, sizeof(text), "%.0f bytes", bytes);
  }
  return text;
}

// What a header says: `stored_bytes` of samples (the codec's input before compression) that the file's
// `file_bytes` must be able to hold at `ratio`.
struct HeaderClaim {
  ImageHeader header;
  bool parsed = false;  // false: the header could not be read; the decoder reports why
  double stored_bytes = 0;
  double ratio = 1;
  double slack = kSlackBytes;  // 0 where the exact size is known
};

void CheckClaim(const std::string& path, const HeaderClaim& claim, size_t file_bytes, int channels) {
  const ImageHeader& h = claim.header;
  CheckSize(path, h.format.c_str(), h.width, h.height);
  if (claim.stored_bytes <= claim.ratio * static_cast<double>(file_bytes) + claim.slack) return;
  MVS2_THROW(path << ": cannot decode " << h.format << ": header says " << h.width << "x" << h.height << " ("
                  << HumanBytes(static_cast<double>(h.width) * h.height * channels) << " of pixels), more than a "
                  << file_bytes << "-byte file can hold");
}

uint32_t Be32(const std::string& d, size_t pos) {
  return static_cast<uint32_t>(static_cast<uint8_t>(d[pos])) << 24 |
         static_cast<uint32_t>(static_cast<uint8_t>(d[pos + 1])) << 16 |
         static_cast<uint32_t>(static_cast<uint8_t>(d[pos + 2])) << 8 | static_cast<uint8_t>(d[pos + 3]);
}

HeaderClaim ClaimPng(const std::string& d) {
  HeaderClaim claim;
  claim.header.format = "PNG";
  if (d.size() < 8 + 8 + 13 || d.compare(12, 4, "IHDR") != 0) return claim;
  claim.header.width = static_cast<long long>(Be32(d, 16));
  claim.header.height = static_cast<long long>(Be32(d, 20));
  const int bit_depth = static_cast<uint8_t>(d[24]);
  const int colour_type = static_cast<uint8_t>(d[25]);
  const int samples = colour_type == 2 ? 3 : colour_type == 4 ? 2 : colour_type == 6 ? 4 : 1;
  // The filtered rows deflate compresses hold at least every pixel's bits (interlacing only adds filter bytes).
  claim.stored_bytes = static_cast<double>(claim.header.width) * claim.header.height * samples * bit_depth / 8;
  claim.ratio = kDeflateRatio;
  claim.parsed = true;
  return claim;
}

HeaderClaim ClaimJpeg(const std::string& d) {
  HeaderClaim claim;
  claim.header.format = "JPEG";
  auto byte = [&](size_t i) { return static_cast<uint8_t>(d[i]); };
  size_t pos = 2;
  while (pos + 4 <= d.size()) {
    if (byte(pos) != 0xFF) return claim;
    while (pos < d.size() && byte(pos) == 0xFF) ++pos;
    if (pos + 3 > d.size()) return claim;
    const uint8_t marker = byte(pos++);
    if (marker == 0x01 || (marker >= 0xD0 && marker <= 0xD7)) continue;
    if (marker == 0xD9 || marker == 0xDA) return claim;  // no frame header before the scans
    const size_t length = (size_t(byte(pos)) << 8) | byte(pos + 1);
    const bool sof = marker >= 0xC0 && marker <= 0xCF && marker != 0xC4 && marker != 0xC8 && marker != 0xCC;
    if (sof) {
      if (length < 8 || pos + 7 > d.size()) return claim;
      claim.header.height = (static_cast<long long>(byte(pos + 3)) << 8) | byte(pos + 4);
      claim.header.width = (static_cast<long long>(byte(pos + 5)) << 8) | byte(pos + 6);
      if (claim.header.height == 0) return claim;  // the height comes later (DNL), which libjpeg refuses
      const bool arithmetic = marker >= 0xC9;
      claim.stored_bytes = static_cast<double>(claim.header.width) * claim.header.height;
      claim.ratio = arithmetic ? kArithmeticJpegPixelsPerByte : kJpegPixelsPerByte;
      claim.parsed = true;
      return claim;
    }
    if (length < 2) return claim;
    pos += length;
  }
  return claim;
}

// libtiff on the bytes already read, for the header only.
struct TiffMemory {
  const std::string* data;
  toff_t pos = 0;
};
tmsize_t TiffMemoryRead(thandle_t h, void* out, tmsize_t size) {
  auto* m = static_cast<TiffMemory*>(h);
  if (size < 0 || m->pos >= m->data->size()) return 0;
  const size_t n = std::min<size_t>(static_cast<size_t>(size), m->data->size() - m->pos);
  std::memcpy(out, m->data->data() + m->pos, n);
  m->pos += n;
  return static_cast<tmsize_t>(n);
}
tmsize_t TiffMemoryWrite(thandle_t, void*, tmsize_t) { return -1; }
toff_t TiffMemorySeek(thandle_t h, toff_t offset, int whence) {
  auto* m = static_cast<TiffMemory*>(h);
  const toff_t base = whence == SEEK_SET ? 0 : whence == SEEK_CUR ? m->pos : m->data->size();
  m->pos = base + offset;
  return m->pos;
}
int TiffMemoryClose(thandle_t) { return 0; }
toff_t TiffMemorySize(thandle_t h) { return static_cast<TiffMemory*>(h)->data->size(); }
int TiffMemoryMap(thandle_t, void**, toff_t*) { return 0; }
void TiffMemoryUnmap(thandle_t, void*, toff_t) {}

HeaderClaim ClaimTiff(const std::string& path, const std::string& d) {
  HeaderClaim claim;
  claim.header.format = "TIFF";
  TiffMemory memory{&d};
  std::string message;
  TIFFOpenOptions* options = TIFFOpenOptionsAlloc();
  TIFFOpenOptionsSetErrorHandlerExtR(options, TiffHandler, &message);
  TIFFOpenOptionsSetWarningHandlerExtR(options, TiffIgnore, nullptr);
  TIFF* tif = TIFFClientOpenExt(path.c_str(), "rm", &memory, TiffMemoryRead, TiffMemoryWrite, TiffMemorySeek,
                                TiffMemoryClose, TiffMemorySize, TiffMemoryMap, TiffMemoryUnmap, options);
  TIFFOpenOptionsFree(options);
  if (tif == nullptr) return claim;
  uint32_t width = 0, height = 0;
  uint16_t bits = 1, samples = 1, compression = COMPRESSION_NONE;
  TIFFGetField(tif, TIFFTAG_IMAGEWIDTH, &width);
  TIFFGetField(tif, TIFFTAG_IMAGELENGTH, &height);
  TIFFGetFieldDefaulted(tif, TIFFTAG_BITSPERSAMPLE, &bits);
  TIFFGetFieldDefaulted(tif, TIFFTAG_SAMPLESPERPIXEL, &samples);
  TIFFGetFieldDefaulted(tif, TIFFTAG_COMPRESSION, &compression);
  TIFFClose(tif);
  claim.header.width = width;
  claim.header.height = height;
  const double pixels = static_cast<double>(width) * height;
  claim.stored_bytes = pixels * std::max<int>(samples, 1) * std::max<int>(bits, 1) / 8;
  switch (compression) {
    case COMPRESSION_NONE: claim.ratio = 1; break;
    case COMPRESSION_PACKBITS: claim.ratio = kPackBitsRatio; break;
    case COMPRESSION_LZW: claim.ratio = kLzwRatio; break;
    case COMPRESSION_ADOBE_DEFLATE:
    case COMPRESSION_DEFLATE: claim.ratio = kDeflateRatio; break;
    case COMPRESSION_JPEG:
    case COMPRESSION_OJPEG:
      claim.stored_bytes = pixels;
      claim.ratio = kJpegPixelsPerByte;
      break;
    default: claim.ratio = kOtherTiffRatio;
  }
  claim.parsed = true;
  return claim;
}

HeaderClaim ClaimBmp(const std::string& d) {
  HeaderClaim claim;
  claim.header.format = "BMP";
  if (d.size() < 34) return claim;
  const uint32_t offset = Le32(d, 10);
  const long long width = static_cast<int32_t>(Le32(d, 18));
  const long long height = std::llabs(static_cast<int32_t>(Le32(d, 22)));
  const int bpp = std::max<int>(Le16(d, 28), 1);
  const uint32_t compression = Le32(d, 30);
  claim.header.width = width;
  claim.header.height = height;
  if (compression == 0) {
    // Uncompressed rows, 4-byte aligned, after the pixel data's offset: all must be there.
    claim.stored_bytes = static_cast<double>((width * bpp + 31) / 32 * 4) * height + offset;
    claim.ratio = 1;
    claim.slack = 0;
  } else {
    // RLE and friends (OpenCV reads them): a delta escape skips up to 255x255 pixels in 4 bytes.
    claim.stored_bytes = static_cast<double>(width) * height;
    claim.ratio = 16384;
  }
  claim.parsed = true;
  return claim;
}

HeaderClaim ClaimPnm(const std::string& d) {
  HeaderClaim claim;
  claim.header.format = "PGM/PPM";
  const char kind = d[1];
  size_t pos = 2;
  long long values[3] = {0, 0, 255};
  const int count = kind == '1' || kind == '4' ? 2 : 3;  // bitmaps have no maxval
  for (int k = 0; k < count; ++k) {
    while (pos < d.size() && (d[pos] == '#' || std::isspace(static_cast<unsigned char>(d[pos])))) {
      if (d[pos] == '#') {
        while (pos < d.size() && d[pos] != '\n') ++pos;
      } else {
        ++pos;
      }
    }
    const size_t begin = pos;
    while (pos < d.size() && pos - begin < 9 && std::isdigit(static_cast<unsigned char>(d[pos]))) ++pos;
    if (pos == begin) return claim;
    values[k] = std::atoll(d.substr(begin, pos - begin).c_str());
  }
  claim.header.width = values[0];
  claim.header.height = values[1];
  const double pixels = static_cast<double>(values[0]) * values[1];
  const int samples = kind == '3' || kind == '6' ? 3 : 1;
  if (kind == '5' || kind == '6') {
    claim.stored_bytes = pixels * samples * (values[2] > 255 ? 2 : 1) + pos;
  } else if (kind == '4') {
    claim.stored_bytes = std::ceil(values[0] / 8.0) * values[1] + pos;
  } else {
    claim.stored_bytes = pixels * samples + pos;  // ASCII: at least a digit a sample
  }
  claim.ratio = 1;
  claim.slack = 0;
  claim.parsed = true;
  return claim;
}

bool StartsWith(const std::string& data, const char* magic, size_t n) {
  return data.size() >= n && std::memcmp(data.data(), magic, n) == 0;
}

bool IsTiff(const std::string& d) {
  return StartsWith(d, "II*\0", 4) || StartsWith(d, "MM\0*", 4) || StartsWith(d, "II+\0", 4) ||
         StartsWith(d, "MM\0+", 4);
}

HeaderClaim Claim(const std::string& path, const std::string& data) {
  if (StartsWith(data, "\x89PNG\r\n\x1a\n", 8)) return ClaimPng(data);
  if (StartsWith(data, "\xff\xd8\xff", 3)) return ClaimJpeg(data);
  if (IsTiff(data)) return ClaimTiff(path, data);
  if (StartsWith(data, "BM", 2)) return ClaimBmp(data);
  if (data.size() >= 2 && data[0] == 'P' && data[1] >= '1' && data[1] <= '6') return ClaimPnm(data);
  return HeaderClaim();
}

// ---------------------------------------------------------------------------------------------------- dispatch

template <int C>
Image8<C> ReadImageFile(const std::string& path) {
  MVS2_CHECK(std::filesystem::is_regular_file(path), path << ": image file does not exist");
  const std::string data = ReadWholeFile(path);
  // BMP and PGM/PPM decoders check their exact sizes themselves, with their own messages.
  if (StartsWith(data, "\x89PNG\r\n\x1a\n", 8) || StartsWith(data, "\xff\xd8\xff", 3) || IsTiff(data)) {
    const HeaderClaim claim = Claim(path, data);
    if (claim.parsed) CheckClaim(path, claim, data.size(), C);
  }
  Image8<C> image;
  if (StartsWith(data, "\x89PNG\r\n\x1a\n", 8)) {
    DecodePng(path, data, &image);
  } else if (StartsWith(data, "\xff\xd8\xff", 3)) {
    DecodeJpeg(path, data, &image);
  } else if (IsTiff(data)) {
    DecodeTiff(path, &image);
  } else if (StartsWith(data, "BM", 2)) {
    DecodeBmp(path, data, &image);
  } else if (data.size() >= 2 && data[0] == 'P' && data[1] >= '1' && data[1] <= '6') {
    DecodePnm(path, data, &image);
  } else {
    MVS2_THROW(path << ": cannot decode the image: no PNG, JPEG, TIFF, BMP or PGM/PPM signature (" << data.size()
                    << " bytes)");
  }
  return image;
}

std::string LowerExtension(const std::string& path) {
  std::string ext = std::filesystem::path(path).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
  return ext;
}

// `pixels` are RGB (channels = 3) or grey (1), already in the layout the format stores.
void WriteImageFile(const std::string& path, const uint8_t* pixels, int width, int height, int channels) {
  MVS2_CHECK(width > 0 && height > 0, path << ": refusing to write an empty image");
  const std::string ext = LowerExtension(path);
  if (ext == ".tif" || ext == ".tiff") {
    WriteFileAtomicPath(path, [&](const std::string& tmp) { EncodeTiff(tmp, pixels, width, height, channels); });
    return;
  }
  std::string encoded;
  if (ext == ".png") {
    encoded = EncodePng(path, pixels, width, height, channels);
  } else if (ext == ".jpg" || ext == ".jpeg") {
    encoded = EncodeJpeg(path, pixels, width, height, channels);
  } else if (ext == ".bmp") {
    encoded = EncodeBmp(pixels, width, height, channels);
  } else if (ext == ".ppm" || ext == ".pgm") {
    encoded = EncodePnm(pixels, width, height, channels);
  } else {
    MVS2_THROW(path << ": cannot write images with extension '" << ext
                    << "' (supported: png, jpg, jpeg, tif, tiff, bmp, ppm, pgm)");
  }
  WriteFileAtomic(path, [&](std::ostream& out) { out.write(encoded.data(), static_cast<std::streamsize>(encoded.size())); });
}

}  // namespace

RgbImage ReadRgbImageFile(const std::string& path) { return ReadImageFile<3>(path); }

ImageHeader ProbeImage(const std::string& path, const std::string& bytes) {
  const HeaderClaim claim = Claim(path, bytes);
  if (claim.header.format.empty()) return claim.header;
  MVS2_CHECK(claim.parsed, path << ": cannot decode " << claim.header.format << " (truncated or corrupt header, "
                                << bytes.size() << " bytes)");
  CheckClaim(path, claim, bytes.size(), 3);
  return claim.header;
}

ImageHeader ProbeImageFile(const std::string& path) {
  MVS2_CHECK(std::filesystem::is_regular_file(path), path << ": image file does not exist");
  return ProbeImage(path, ReadWholeFile(path));
}

Mask ReadGreyImageFile(const std::string& path) { return ReadImageFile<1>(path); }

void WriteRgbImageFile(const std::string& path, const RgbImage& image) {
  MVS2_CHECK(!image.empty(), path << ": refusing to write an empty image");
  if (LowerExtension(path) == ".pgm") {
    Mask grey(image.width(), image.height());
    StoreRgbRow<1>(image.data().data(), 3, image.width() * image.height(), grey.data().data());
    WriteImageFile(path, grey.data().data(), image.width(), image.height(), 1);
    return;
  }
  WriteImageFile(path, image.data().data(), image.width(), image.height(), 3);
}

void WriteGreyImageFile(const std::string& path, const Mask& image) {
  MVS2_CHECK(!image.empty(), path << ": refusing to write an empty image");
  if (LowerExtension(path) == ".ppm") {
    RgbImage rgb(image.width(), image.height());
    StoreGreyRow<3>(image.data().data(), image.width() * image.height(), rgb.data().data());
    WriteImageFile(path, rgb.data().data(), image.width(), image.height(), 3);
    return;
  }
  WriteImageFile(path, image.data().data(), image.width(), image.height(), 1);
}

bool JpegIsComplete(const std::string& b, std::string* why) {
  const size_t n = b.size();
  auto byte = [&](size_t i) { return static_cast<uint8_t>(b[i]); };
  if (n < 4 || byte(0) != 0xFF || byte(1) != 0xD8) {
    *why = "not a JPEG file (no start-of-image marker)";
    return false;
  }
  size_t pos = 2;
  while (pos < n) {
    if (byte(pos) != 0xFF) {
      *why = "corrupt JPEG data (expected a marker at byte " + std::to_string(pos) + ")";
      return false;
    }
    while (pos < n && byte(pos) == 0xFF) ++pos;
    if (pos >= n) break;
    const uint8_t marker = byte(pos++);
    if (marker == 0xD9) return true;
    if (marker == 0x01 || (marker >= 0xD0 && marker <= 0xD7)) continue;
    if (pos + 2 > n) break;
    const size_t length = (size_t(byte(pos)) << 8) | byte(pos + 1);
    if (length < 2) {
      *why = "corrupt JPEG segment length at byte " + std::to_string(pos);
      return false;
    }
    if (pos + length > n) break;
    pos += length;
    if (marker == 0xDA) {
      while (pos + 1 < n && !(byte(pos) == 0xFF && byte(pos + 1) != 0x00 &&
                              !(byte(pos + 1) >= 0xD0 && byte(pos + 1) <= 0xD7))) {
        ++pos;
      }
      if (pos + 1 >= n) break;
    }
  }
  *why = "truncated: the file ends after " + std::to_string(n) + " bytes, before the JPEG end-of-image marker";
  return false;
}

bool PngIsComplete(const std::string& b, std::string* why) {
  static const char kSignature[] = "\x89PNG\r\n\x1a\n";
  if (b.size() < 8 || b.compare(0, 8, kSignature, 8) != 0) {
    *why = "not a PNG file (bad signature)";
    return false;
  }
  size_t pos = 8;
  while (pos + 8 <= b.size()) {
    const size_t length = (size_t(uint8_t(b[pos])) << 24) | (size_t(uint8_t(b[pos + 1])) << 16) |
                          (size_t(uint8_t(b[pos + 2])) << 8) | size_t(uint8_t(b[pos + 3]));
    if (b.compare(pos + 4, 4, "IEND") == 0) return true;
    pos += 12 + length;
  }
  *why = "truncated: the file ends after " + std::to_string(b.size()) + " bytes, before the PNG IEND chunk";
  return false;
}

}  // namespace colmap
}  // namespace mvs2
