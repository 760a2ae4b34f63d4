// Vertex positions of any PLY file (point clouds from COLMAP, OpenMVS, Meshlab, the benchmarks' ground truth),
// without PCL's reader, whose pcl_io library loads VTK (0.04 s at every start of `mvs2`).
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>

namespace mvs2 {
namespace colmap {

// Reads x, y, z of every vertex. Formats: ascii, binary_little_endian and binary_big_endian 1.0. Vertex
// properties may have any scalar type (char/uchar/short/ushort/int/uint/float/double and int8/uint8/.../float64);
// other vertex properties and other elements (faces with list properties, ...) are skipped. Throws one line naming
// the file for: no "ply" magic, a bad header, no vertex element, no x, y or z property, truncated or unparsable
// data. An empty vertex element gives an empty vector (callers decide whether that is an error).
std::vector<Eigen::Vector3f> ReadPlyPoints(const std::string& path);

}  // namespace colmap
}  // namespace mvs2
