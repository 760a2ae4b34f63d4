// Procedural solid textures and image textures for the synthetic scenes.
//
// Solid (3D) textures colour a surface point by its world position, so there are no UV seams, no repeating
// tiles and every object carries its own pattern. They mix coloured Voronoi cells at two scales (blobs and
// corners at several sizes, which SIFT's difference-of-Gaussians finds) with multi-octave gradient noise.
// Everything is a pure function of (seed, position): rendering is deterministic whatever the thread order.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

namespace mvs2 {
namespace synth {

// Integer hashing used by the noise functions and by per-pixel random numbers (order independent).
uint64_t HashCombine(uint64_t a, uint64_t b);
// Uniform in [0, 1) from a hash.
double HashToUnit(uint64_t h);

// Gradient (Perlin-style) noise in about [-1, 1], smooth, with a hashed gradient per lattice point.
double GradientNoise(const Eigen::Vector3d& p, uint64_t seed);
// Fractal sum of `octaves` octaves of GradientNoise, each twice the frequency and half the amplitude, in
// about [-1, 1].
double FractalNoise(const Eigen::Vector3d& p, uint64_t seed, int octaves);

struct SolidTextureParams {
  uint64_t seed = 1;
  // Size of the large Voronoi cells in scene units; the small cells are a quarter of it.
  double cell_size = 0.25;
  // Two anchor colours (linear RGB in [0, 1]); cell colours are drawn around and between them.
  Eigen::Vector3d color_a = Eigen::Vector3d(0.8, 0.3, 0.2);
  Eigen::Vector3d color_b = Eigen::Vector3d(0.2, 0.4, 0.8);
};

class SolidTexture {
 public:
  SolidTexture() = default;
  explicit SolidTexture(const SolidTextureParams& params) : params_(params) {}
  // Linear RGB albedo in [0, 1] at a world point.
  Eigen::Vector3d Albedo(const Eigen::Vector3d& p) const;
  const SolidTextureParams& params() const { return params_; }

 private:
  SolidTextureParams params_;
};

// An RGB image addressed by OBJ texture coordinates: u to the right, v up, (0, 0) the bottom-left corner;
// bilinear lookup, coordinates wrap (OBJ repeats textures).
class ImageTexture {
 public:
  ImageTexture() = default;
  // Reads the image with OpenCV; throws naming the file when it cannot be read.
  static ImageTexture Load(const std::string& path);
  // From linear RGB values in row-major order, top row first.
  ImageTexture(int width, int height, std::vector<Eigen::Vector3f> pixels);

  bool empty() const { return pixels_.empty(); }
  int width() const { return width_; }
  int height() const { return height_; }
  Eigen::Vector3d Lookup(const Eigen::Vector2d& uv) const;

 private:
  int width_ = 0;
  int height_ = 0;
  std::vector<Eigen::Vector3f> pixels_;  // linear RGB
};

// sRGB <-> linear, for textures read from and images written to 8-bit files.
double SrgbToLinear(double v);
double LinearToSrgb(double v);

}  // namespace synth
}  // namespace mvs2
