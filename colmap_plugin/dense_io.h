// COLMAP dense workspace files: depth/normal maps (.bin), patch-match.cfg, fusion.cfg, fused.ply + .vis.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/image.h"
#include "core/map.h"
#include "core/point_cloud.h"

namespace mvs2 {
namespace colmap {

// Map pixels follow COLMAP's dense convention: see core/depth_geometry.h (kMapPixelOffset).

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

// Fields: xyz, normal, rgb and visibility, the indices into the sparse model's image list (file order).
using FusedPoint = ::mvs2::FusedPoint;

// fused.ply exactly as colmap stereo_fusion writes it (binary_little_endian 1.0; float x y z nx ny nz, uchar
// red green blue) and, beside it, PATH.vis (u64 count, then per point u32 n and n u32 image indices).
void WriteFusedPly(const std::string& path, const PointCloud& points);
void WriteFusedPly(const std::string& path, const std::vector<FusedPoint>& points);
// The journal of WriteFusedPly's commit of the pair: DIR/.NAME.commit (NAME = fused.ply).
std::string FusedPlyJournalPath(const std::string& path);
// Reads fused.ply and, when present, PATH.vis (visibility left empty otherwise).
std::vector<FusedPoint> ReadFusedPly(const std::string& path);

// Where COLMAP keeps an image's maps in a dense workspace:
// WORKSPACE/stereo/{depth_maps,normal_maps}/NAME.{geometric,photometric}.bin. `type` is "geometric" or
// "photometric" (anything else throws).
enum class MapKind { kDepth, kNormal };
std::string MapPath(const std::string& workspace, const std::string& image_name, MapKind kind,
                    const std::string& type = "geometric");

// Image files under `images_dir` (recursively; png, jpg, jpeg, tif, tiff, bmp, ppm, pgm, any case), as names
// relative to it with '/' separators, sorted. Hidden files are left out.
std::vector<std::string> ListImages(const std::string& images_dir);

// Images in the formats ListImages accepts, decoded by colmap_plugin/image_codecs.h to the pixels OpenCV gives
// (EXIF orientation not applied). Reads any image as RGB (grey images come back as three equal channels);
// throws naming the file.
RgbImage ReadImage(const std::string& path);
// Writes an image in the format of the path's extension (atomically).
void WriteImage(const std::string& path, const RgbImage& image);
// A mask as stereo_fusion reads it (MASK_PATH/NAME.png, zero = excluded): any image, converted to grey.
Mask ReadMask(const std::string& path);
// Writes a one-channel image (a mask, an occlusion map) in the format of the path's extension (atomically).
void WriteMask(const std::string& path, const Mask& mask);

}  // namespace colmap
}  // namespace mvs2
