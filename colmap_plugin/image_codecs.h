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
// Writing picks the format by the (case-insensitive) extension: .png, .jpg/.jpeg (quality 95), .tif/.tiff,
// .bmp, .ppm, .pgm (grey); any other extension is an error. Writes are atomic (core/file_io.h).
#pragma once

#include <string>

#include "core/image.h"

namespace mvs2 {
namespace colmap {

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
