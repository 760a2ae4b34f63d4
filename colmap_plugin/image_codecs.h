// 8-bit image files read and written with the system codec libraries (libpng, libjpeg-turbo, libtiff) and small
// readers of our own for BMP and PGM/PPM. They replace OpenCV's imgcodecs, whose Debian build loads about 130
// shared libraries (0.14 s at every start of `mvs2`), and decode to the same pixels as cv::imread with
// IMREAD_COLOR | IMREAD_IGNORE_ORIENTATION or IMREAD_GRAYSCALE (image_codecs_test.cc checks it).
//
// Reading picks the codec by the file's signature (magic bytes), never by its extension:
//   PNG   any bit depth, palette, grey, grey+alpha, RGB(A); 16-bit samples keep their top 8 bits; alpha is
//         dropped (not composited), no gamma conversion.
//   JPEG  baseline and progressive; grey, YCbCr/RGB, CMYK/YCCK (converted to RGB as OpenCV does).
//   TIFF  whatever libtiff's RGBA interface reads (top-left origin, alpha dropped).
//   BMP   uncompressed (BI_RGB) 8-bit palette, 24-bit and 32-bit, bottom-up or top-down; anything else is an
//         error saying what is not supported.
//   PGM/PPM binary P5/P6; maxval > 255 keeps the top 8 bits of the 16-bit samples.
// EXIF orientation is NOT applied: like COLMAP, pixels are used as stored, so cameras and images agree.
// Truncated or corrupt files are errors (never padded images): mvs2::Error with one line
// "PATH: cannot decode PNG (libpng: <message>)" and the like.
//
// Headers are bounded before anything is allocated: besides at most 2^20 pixels a side and 2^30 in all, an
// image must fit in its file at its codec's largest expansion (deflate 1032:1, Huffman JPEG 2048 pixels a
// byte, uncompressed samples all present; image_codecs.cc lists them), else one line
// "PATH: cannot decode PNG: header says 30000x30000 (2.7 GB of pixels), more than a 100-byte file can hold".
//
// Writing picks the format by the (case-insensitive) extension: .png, .jpg/.jpeg (quality 95), .tif/.tiff,
// .bmp, .ppm, .pgm (grey); any other extension is an error. Writes are atomic (core/file_io.h).
#pragma once

#include <string>

#include "core/image.h"

namespace mvs2 {
namespace colmap {

// What a file's header says, read and bounded as above without decoding: for callers that decode with OpenCV
// (which reads more formats, and whose errors do not name the file).
struct ImageHeader {
  std::string format;  // "PNG", "JPEG", "TIFF", "BMP", "PGM/PPM"; empty: a signature none of these has
  long long width = 0;
  long long height = 0;
};
// `bytes` are the whole file `path` (named in errors). An unknown signature returns an empty format: the caller
// decides. A known one whose header is unreadable, out of the absolute limits or more than the file can hold
// (counted as RGB pixels) throws mvs2::Error with one line naming the file.
ImageHeader ProbeImage(const std::string& path, const std::string& bytes);
ImageHeader ProbeImageFile(const std::string& path);

// Colour images: grey files come back with R = G = B.
RgbImage ReadRgbImageFile(const std::string& path);
// Grey images: colour files are converted with OpenCV's IMREAD_GRAYSCALE weights (0.299 R + 0.587 G + 0.114 B;
// for PNG and JPEG the codec's own conversion, as OpenCV uses it).
Mask ReadGreyImageFile(const std::string& path);

// A .pgm path stores the image converted to grey with the weights above; every other format stores RGB.
void WriteRgbImageFile(const std::string& path, const RgbImage& image);
// Stored as one grey channel (PNG, JPEG, TIFF, PGM, 8-bit palette BMP); a .ppm path stores R = G = B.
void WriteGreyImageFile(const std::string& path, const Mask& image);

// Completeness of a file's bytes by its container structure, without decoding: a file that ends before its
// format says it does is truncated, even where a decoder (libjpeg) would fill in the missing rows with grey
// and carry on. False with the reason in `why` otherwise.
// JPEG: the segments are walked to the end-of-image marker (entropy-coded data after each SOS is scanned for
// the next marker); data after EOI (e.g. an appended video) is allowed.
bool JpegIsComplete(const std::string& bytes, std::string* why);
// PNG: the chunks are walked to IEND.
bool PngIsComplete(const std::string& bytes, std::string* why);

}  // namespace colmap
}  // namespace mvs2
