#include "pipelines/synth/texture.h"

#include <algorithm>
#include <cmath>
#include <filesystem>


#include "colmap_plugin/dense_io.h"
#include "core/error.h"

namespace mvs2 {
namespace synth {

namespace {

uint64_t SplitMix64(uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

// One mixing round per lattice cell: the texture evaluates dozens of cells per shaded sample.
uint64_t HashCell(int64_t x, int64_t y, int64_t z, uint64_t seed) {
  const uint64_t h = seed ^ (static_cast<uint64_t>(x) * 0x9E3779B97F4A7C15ull) ^
                     (static_cast<uint64_t>(y) * 0xC2B2AE3D27D4EB4Full) ^ (static_cast<uint64_t>(z) * 0x165667B19E3779F9ull);
  return SplitMix64(h);
}

double Fade(double t) { return t * t * t * (t * (t * 6 - 15) + 10); }

// The 12 cube-edge directions of improved Perlin noise, padded to 16 (a table lookup, no branches).
double Gradient(uint64_t h, double x, double y, double z) {
  static constexpr signed char kGradients[16][3] = {{1, 1, 0}, {-1, 1, 0}, {1, -1, 0}, {-1, -1, 0}, {1, 0, 1},  {-1, 0, 1},
                                                    {1, 0, -1}, {-1, 0, -1}, {0, 1, 1}, {0, -1, 1}, {0, 1, -1}, {0, -1, -1},
                                                    {1, 1, 0}, {-1, 1, 0}, {0, -1, 1}, {0, -1, -1}};
  const signed char* g = kGradients[h >> 60];
  return g[0] * x + g[1] * y + g[2] * z;
}

struct VoronoiResult {
  uint64_t id = 0;      // hash of the nearest cell
  double f1 = 1e18;     // distance to the nearest feature point (cell units); squared while searching
  double f2 = 1e18;     // distance to the second nearest
};

VoronoiResult Voronoi(const Eigen::Vector3d& p, uint64_t seed) {
  const Eigen::Vector3d base = p.array().floor();
  VoronoiResult result;
  for (int dz = -1; dz <= 1; ++dz) {
    for (int dy = -1; dy <= 1; ++dy) {
      for (int dx = -1; dx <= 1; ++dx) {
        const int64_t cx = static_cast<int64_t>(base.x()) + dx;
        const int64_t cy = static_cast<int64_t>(base.y()) + dy;
        const int64_t cz = static_cast<int64_t>(base.z()) + dz;
        const uint64_t h = HashCell(cx, cy, cz, seed);
        // Three 21-bit fractions of the one hash place the cell's feature point.
        constexpr double kScale = 0.8 / 2097152.0;
        const Eigen::Vector3d feature(cx + 0.1 + kScale * static_cast<double>(h & 0x1FFFFF),
                                      cy + 0.1 + kScale * static_cast<double>((h >> 21) & 0x1FFFFF),
                                      cz + 0.1 + kScale * static_cast<double>((h >> 42) & 0x1FFFFF));
        const double d = (feature - p).squaredNorm();
        if (d < result.f1) {
          result.f2 = result.f1;
          result.f1 = d;
          result.id = h;
        } else if (d < result.f2) {
          result.f2 = d;
        }
      }
    }
  }
  result.f1 = std::sqrt(result.f1);
  result.f2 = std::sqrt(result.f2);
  return result;
}

}  // namespace

uint64_t HashCombine(uint64_t a, uint64_t b) { return SplitMix64(a ^ SplitMix64(b + 0x632BE59BD9B4E019ull)); }

double HashToUnit(uint64_t h) { return static_cast<double>(SplitMix64(h) >> 11) * (1.0 / 9007199254740992.0); }

double GradientNoise(const Eigen::Vector3d& p, uint64_t seed) {
  const double fx = std::floor(p.x()), fy = std::floor(p.y()), fz = std::floor(p.z());
  const int64_t ix = static_cast<int64_t>(fx), iy = static_cast<int64_t>(fy), iz = static_cast<int64_t>(fz);
  const double x = p.x() - fx, y = p.y() - fy, z = p.z() - fz;
  const double u = Fade(x), v = Fade(y), w = Fade(z);
  double corner[2][2][2];
  for (int k = 0; k < 2; ++k)
    for (int j = 0; j < 2; ++j)
      for (int i = 0; i < 2; ++i)
        corner[k][j][i] = Gradient(HashCell(ix + i, iy + j, iz + k, seed), x - i, y - j, z - k);
  auto lerp = [](double a, double b, double t) { return a + t * (b - a); };
  const double x00 = lerp(corner[0][0][0], corner[0][0][1], u), x10 = lerp(corner[0][1][0], corner[0][1][1], u);
  const double x01 = lerp(corner[1][0][0], corner[1][0][1], u), x11 = lerp(corner[1][1][0], corner[1][1][1], u);
  return lerp(lerp(x00, x10, v), lerp(x01, x11, v), w);
}

double FractalNoise(const Eigen::Vector3d& p, uint64_t seed, int octaves) {
  double sum = 0, amplitude = 1, norm = 0;
  Eigen::Vector3d q = p;
  for (int i = 0; i < octaves; ++i) {
    sum += amplitude * GradientNoise(q, HashCombine(seed, static_cast<uint64_t>(i)));
    norm += amplitude;
    amplitude *= 0.5;
    q *= 2.03;  // not exactly 2, so octave lattices do not line up
  }
  return sum / norm;
}

Eigen::Vector3d SolidTexture::Albedo(const Eigen::Vector3d& p) const {
  const double cell = params_.cell_size;
  const VoronoiResult large = Voronoi(p / cell, params_.seed);
  const VoronoiResult small = Voronoi(p / (0.25 * cell), HashCombine(params_.seed, 11));

  // Cell colour: between the two anchors, with a per-channel swing and now and then a very light or dark cell.
  const double t = HashToUnit(large.id);
  Eigen::Vector3d color = (1 - t) * params_.color_a + t * params_.color_b;
  for (int c = 0; c < 3; ++c) color[c] += 0.5 * (HashToUnit(HashCombine(large.id, 100 + c)) - 0.5);
  const double tone = HashToUnit(HashCombine(large.id, 200));
  if (tone < 0.12) color *= 0.25;
  if (tone > 0.88) color = 0.3 * color + Eigen::Vector3d::Constant(0.7);

  const double small_gain = 0.55 + 0.9 * HashToUnit(small.id);
  const double noise = FractalNoise(p * (3.0 / cell), HashCombine(params_.seed, 23), 4);
  double gain = small_gain * (1.0 + 0.45 * noise);
  if (large.f2 - large.f1 < 0.05) gain *= 0.35;  // dark seams between the large cells: corners for SIFT
  color *= gain;
  for (int c = 0; c < 3; ++c) color[c] = std::clamp(color[c], 0.02, 1.0);
  return color;
}

double SrgbToLinear(double v) { return v <= 0.04045 ? v / 12.92 : std::pow((v + 0.055) / 1.055, 2.4); }

double LinearToSrgb(double v) {
  v = std::clamp(v, 0.0, 1.0);
  return v <= 0.0031308 ? 12.92 * v : 1.055 * std::pow(v, 1.0 / 2.4) - 0.055;
}

ImageTexture::ImageTexture(int width, int height, std::vector<Eigen::Vector3f> pixels)
    : width_(width), height_(height), pixels_(std::move(pixels)) {
  MVS2_CHECK(width > 0 && height > 0 && pixels_.size() == static_cast<size_t>(width) * height,
             "image texture " << width << "x" << height << " needs " << static_cast<size_t>(width) * height
                              << " pixels, got " << pixels_.size());
}

ImageTexture ImageTexture::Load(const std::string& path) {
  MVS2_CHECK(std::filesystem::is_regular_file(path), "cannot read texture image " << path << ": file does not exist");
  const RgbImage image = colmap::ReadImage(path);
  std::vector<Eigen::Vector3f> pixels(static_cast<size_t>(image.width()) * image.height());
  for (int r = 0; r < image.height(); ++r) {
    for (int c = 0; c < image.width(); ++c) {
      const uint8_t* rgb = image.pixel(r, c);
      pixels[static_cast<size_t>(r) * image.width() + c] =
          Eigen::Vector3f(static_cast<float>(SrgbToLinear(rgb[0] / 255.0)), static_cast<float>(SrgbToLinear(rgb[1] / 255.0)),
                          static_cast<float>(SrgbToLinear(rgb[2] / 255.0)));
    }
  }
  return ImageTexture(image.width(), image.height(), std::move(pixels));
}

Eigen::Vector3d ImageTexture::Lookup(const Eigen::Vector2d& uv) const {
  MVS2_CHECK(!empty(), "lookup in an empty image texture");
  // Texel centres at (i + 0.5) / width; v = 0 is the bottom row.
  const double x = (uv.x() - std::floor(uv.x())) * width_ - 0.5;
  const double y = (1.0 - (uv.y() - std::floor(uv.y()))) * height_ - 0.5;
  const double fx = std::floor(x), fy = std::floor(y);
  const double ax = x - fx, ay = y - fy;
  auto texel = [&](int c, int r) -> Eigen::Vector3d {
    c = ((c % width_) + width_) % width_;
    r = std::clamp(r, 0, height_ - 1);
    return pixels_[static_cast<size_t>(r) * width_ + c].cast<double>();
  };
  const int c0 = static_cast<int>(fx), r0 = static_cast<int>(fy);
  return (1 - ay) * ((1 - ax) * texel(c0, r0) + ax * texel(c0 + 1, r0)) +
         ay * ((1 - ax) * texel(c0, r0 + 1) + ax * texel(c0 + 1, r0 + 1));
}

}  // namespace synth
}  // namespace mvs2
