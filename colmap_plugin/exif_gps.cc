#include "colmap_plugin/exif_gps.h"

#include <cmath>
#include <cstdint>

#include "core/error.h"

namespace mvs2 {
namespace colmap {

namespace {

constexpr double kEarthRadius = 6371000.0;
constexpr double kPi = 3.14159265358979323846;

void Put16(std::string* out, uint32_t v) {
  out->push_back(static_cast<char>((v >> 8) & 0xff));
  out->push_back(static_cast<char>(v & 0xff));
}
void Put32(std::string* out, uint32_t v) {
  Put16(out, v >> 16);
  Put16(out, v & 0xffff);
}
// One 12-byte IFD entry (big-endian TIFF): tag, type, count, and the value or the offset of the value.
void PutEntry(std::string* out, uint16_t tag, uint16_t type, uint32_t count, const std::string& inline_value) {
  Put16(out, tag);
  Put16(out, type);
  Put32(out, count);
  std::string value = inline_value;
  value.resize(4, '\0');
  *out += value;
}
std::string Offset(uint32_t offset) {
  std::string s;
  Put32(&s, offset);
  return s;
}
void PutRational(std::string* out, uint32_t numerator, uint32_t denominator) {
  Put32(out, numerator);
  Put32(out, denominator);
}
// |degrees| as d, m, s rationals; seconds in 1/10000.
void PutDegrees(std::string* out, double degrees) {
  const uint64_t tenths_of_ms = static_cast<uint64_t>(std::llround(std::abs(degrees) * 3600.0 * 10000.0));
  const uint32_t d = static_cast<uint32_t>(tenths_of_ms / (3600ull * 10000));
  const uint32_t m = static_cast<uint32_t>((tenths_of_ms / (60ull * 10000)) % 60);
  const uint32_t s = static_cast<uint32_t>(tenths_of_ms % (60ull * 10000));
  PutRational(out, d, 1);
  PutRational(out, m, 1);
  PutRational(out, s, 10000);
}

}  // namespace

std::string AddExifGps(const std::string& jpeg, const GpsPosition& gps) {
  MVS2_CHECK(jpeg.size() >= 4 && static_cast<uint8_t>(jpeg[0]) == 0xff && static_cast<uint8_t>(jpeg[1]) == 0xd8,
             "AddExifGps: the bytes are not a JPEG file (no start-of-image marker)");
  MVS2_CHECK(!(static_cast<uint8_t>(jpeg[2]) == 0xff && static_cast<uint8_t>(jpeg[3]) == 0xe1),
             "AddExifGps: the JPEG already has an EXIF segment");
  MVS2_CHECK(std::isfinite(gps.latitude_deg) && std::abs(gps.latitude_deg) <= 90.0,
             "AddExifGps: latitude " << gps.latitude_deg << " is not in [-90, 90]");
  MVS2_CHECK(std::isfinite(gps.longitude_deg) && std::abs(gps.longitude_deg) <= 180.0,
             "AddExifGps: longitude " << gps.longitude_deg << " is not in [-180, 180]");
  MVS2_CHECK(std::isfinite(gps.altitude_m) && std::abs(gps.altitude_m) < 4.0e6,
             "AddExifGps: altitude " << gps.altitude_m << " m is out of range");
  // TIFF header, IFD0 with one entry (the GPS IFD's offset), the GPS IFD with seven entries, then the rationals.
  constexpr uint32_t kIfd0 = 8, kGpsIfd = kIfd0 + 2 + 12 + 4, kNumGps = 7, kData = kGpsIfd + 2 + 12 * kNumGps + 4;
  constexpr uint16_t kByte = 1, kAscii = 2, kLong = 4, kRational = 5;
  std::string tiff = "MM";
  Put16(&tiff, 42);
  Put32(&tiff, kIfd0);
  Put16(&tiff, 1);
  PutEntry(&tiff, 0x8825, kLong, 1, Offset(kGpsIfd));  // GPSInfo
  Put32(&tiff, 0);
  Put16(&tiff, kNumGps);
  PutEntry(&tiff, 0x0000, kByte, 4, std::string("\x02\x03\x00\x00", 4));  // GPSVersionID 2.3
  PutEntry(&tiff, 0x0001, kAscii, 2, gps.latitude_deg >= 0 ? "N" : "S");
  PutEntry(&tiff, 0x0002, kRational, 3, Offset(kData));
  PutEntry(&tiff, 0x0003, kAscii, 2, gps.longitude_deg >= 0 ? "E" : "W");
  PutEntry(&tiff, 0x0004, kRational, 3, Offset(kData + 24));
  PutEntry(&tiff, 0x0005, kByte, 1, std::string(1, gps.altitude_m >= 0 ? '\0' : '\1'));  // above / below sea level
  PutEntry(&tiff, 0x0006, kRational, 1, Offset(kData + 48));
  Put32(&tiff, 0);
  PutDegrees(&tiff, gps.latitude_deg);
  PutDegrees(&tiff, gps.longitude_deg);
  PutRational(&tiff, static_cast<uint32_t>(std::llround(std::abs(gps.altitude_m) * 1000.0)), 1000);
  const std::string payload = std::string("Exif\0\0", 6) + tiff;
  std::string segment = "\xff\xe1";
  Put16(&segment, static_cast<uint32_t>(payload.size() + 2));
  return jpeg.substr(0, 2) + segment + payload + jpeg.substr(2);
}

GpsPosition GpsFromLocal(const GpsPosition& origin, const Eigen::Vector3d& east_north_up_m) {
  GpsPosition p;
  p.latitude_deg = origin.latitude_deg + east_north_up_m.y() / kEarthRadius * 180.0 / kPi;
  p.longitude_deg = origin.longitude_deg + east_north_up_m.x() /
                                               (kEarthRadius * std::cos(origin.latitude_deg * kPi / 180.0)) * 180.0 /
                                               kPi;
  p.altitude_m = origin.altitude_m + east_north_up_m.z();
  return p;
}

double GpsHorizontalDistance(const GpsPosition& a, const GpsPosition& b) {
  const double mean_lat = 0.5 * (a.latitude_deg + b.latitude_deg) * kPi / 180.0;
  const double dx = (b.longitude_deg - a.longitude_deg) * kPi / 180.0 * std::cos(mean_lat) * kEarthRadius;
  const double dy = (b.latitude_deg - a.latitude_deg) * kPi / 180.0 * kEarthRadius;
  return std::hypot(dx, dy);
}

}  // namespace colmap
}  // namespace mvs2
