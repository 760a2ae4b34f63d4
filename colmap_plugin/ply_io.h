// Vertex positions of any PLY file (point clouds from COLMAP, OpenMVS, Meshlab, the benchmarks' ground truth)
// and triangle meshes,
// without PCL's reader, whose pcl_io library loads VTK (0.04 s at every start of `mvs2`).
#pragma once

#include <array>
#include <cstdint>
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

// A triangle mesh (colmap poisson_mesher's meshed-poisson.ply, or any PLY with a face element).
struct PlyMesh {
  std::vector<Eigen::Vector3f> vertices;
  std::vector<std::array<uint8_t, 3>> colors;      // per vertex; zero where the file has no red/green/blue
  std::vector<std::array<uint32_t, 3>> triangles;  // faces with more than 3 vertices split into a fan
};

// Reads vertices (x, y, z and, when present, red, green, blue) and the faces' vertex_indices (or vertex_index)
// lists, with the checks of ReadPlyPoints, plus: every face names an existing vertex. A file without faces
// gives no triangles.
PlyMesh ReadPlyMesh(const std::string& path);

}  // namespace colmap
}  // namespace mvs2
