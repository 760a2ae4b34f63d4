// GPS positions in photos: the EXIF GPS block that cameras and phones write into JPEG files, and that colmap's
// feature_extractor reads into the database's position priors (images.prior_tx/ty/tz = latitude, longitude,
// altitude), where the spatial matcher finds them. Writing it lets rendered scenes carry GPS like drone photos.
#pragma once

#include <string>

#include <Eigen/Core>

namespace mvs2 {
namespace colmap {

struct GpsPosition {
  double latitude_deg = 0.0;   // north positive, [-90, 90]
  double longitude_deg = 0.0;  // east positive, [-180, 180]
  double altitude_m = 0.0;     // above sea level
};

// `jpeg` (the bytes of a JPEG file) with an EXIF APP1 segment that holds only the GPS position, inserted after
// the start-of-image marker. Latitude and longitude are written as degrees, minutes and seconds with 1/10000 s
// resolution (3 mm), altitude to the millimetre. Throws when `jpeg` does not start like a JPEG file, already has
// an EXIF segment, or the position is out of range.
std::string AddExifGps(const std::string& jpeg, const GpsPosition& gps);

// The position `east_north_up_m` metres from `origin` in its local tangent plane (spherical Earth of radius
// 6371 km: good to centimetres over a few kilometres, which is what a photo set spans).
GpsPosition GpsFromLocal(const GpsPosition& origin, const Eigen::Vector3d& east_north_up_m);

// Horizontal distance in metres between two positions (the same spherical Earth; equirectangular, exact enough
// below tens of kilometres).
double GpsHorizontalDistance(const GpsPosition& a, const GpsPosition& b);

}  // namespace colmap
}  // namespace mvs2
