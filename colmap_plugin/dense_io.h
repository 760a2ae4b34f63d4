// COLMAP dense workspace files: depth/normal maps (.bin), patch-match.cfg, fusion.cfg, fused.ply + .vis.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/map.h"

namespace mvs2 {
namespace colmap {

// Map files: ASCII "W&H&C&" then W*H*C little-endian float32, planar. Reading checks the header, the channel
// count and the file size, and throws naming the file and the problem.
DepthMap ReadDepthMap(const std::string& path);
NormalMap ReadNormalMap(const std::string& path);
void WriteDepthMap(const std::string& path, const DepthMap& map);
void WriteNormalMap(const std::string& path, const NormalMap& map);

// stereo/patch-match.cfg: pairs of lines, the reference image name, then "__auto__, N", "__all__" or a
// comma-separated list of source image names.
struct PatchMatchEntry {
  std::string ref_image;
  enum class Kind { kList, kAuto, kAll } kind = Kind::kList;
  int auto_count = 0;                   // for kAuto
  std::vector<std::string> src_images;  // for kList
};
std::vector<PatchMatchEntry> ReadPatchMatchConfig(const std::string& path);
void WritePatchMatchConfig(const std::string& path, const std::vector<PatchMatchEntry>& entries);

// stereo/fusion.cfg: one image name per line.
std::vector<std::string> ReadFusionConfig(const std::string& path);
void WriteFusionConfig(const std::string& path, const std::vector<std::string>& image_names);

struct FusedPoint {
  Eigen::Vector3f xyz = Eigen::Vector3f::Zero();
  Eigen::Vector3f normal = Eigen::Vector3f::Zero();
  Eigen::Matrix<uint8_t, 3, 1> rgb = Eigen::Matrix<uint8_t, 3, 1>::Zero();
  std::vector<uint32_t> visibility;  // indices into the sparse model's image list (file order)
};

// fused.ply exactly as colmap stereo_fusion writes it (binary_little_endian 1.0; float x y z nx ny nz, uchar
// red green blue) and, beside it, PATH.vis (u64 count, then per point u32 n and n u32 image indices).
void WriteFusedPly(const std::string& path, const std::vector<FusedPoint>& points);
// Reads fused.ply and, when present, PATH.vis (visibility left empty otherwise).
std::vector<FusedPoint> ReadFusedPly(const std::string& path);

}  // namespace colmap
}  // namespace mvs2
