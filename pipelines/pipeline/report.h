// OUT/report.html of `mvs2-pipeline`: one self-contained page (every image embedded as a base64 PNG) with the
// stage times, the registered images, an interactive 3D view of the cloud, mesh and cameras (report_viewer.h),
// per-view thumbnails of the image and its depth, confidence and occlusion maps (colour-mapped), and two fixed
// previews of the fused cloud rendered by point splatting with a z-buffer (no display, no GPU), which stay
// where WebGL is missing.
//
// Torch-free and OpenCV-free header: images are core's RgbImage; OpenCV stays in report.cc.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Geometry>

#include "core/camera.h"
#include "core/image.h"
#include "core/map.h"
#include "core/point_cloud.h"
#include "core/pose.h"
#include "core/view.h"
#include "pipelines/pipeline/report_viewer.h"

namespace mvs2 {
namespace report {

// Depth in OpenCV's TURBO colour map between `lo` (blue) and `hi` (red); lo >= hi: the 2nd and 98th percentiles
// of the valid depths. Invalid pixels (<= 0) are black.
RgbImage ColorizeDepth(const DepthMap& depth, double lo = 0.0, double hi = 0.0);
// Confidence in [0, 1] in VIRIDIS (values outside are clamped).
RgbImage ColorizeConfidence(const DepthMap& confidence);
// Occlusion maps (1 = failed the cross-view check, 0 = consistent) in INFERNO: occluded pixels are bright.
RgbImage ColorizeOcclusion(const DepthMap& occlusion);

// Shrinks (never enlarges) to at most `max_width` columns, keeping the aspect ratio (area interpolation).
RgbImage Thumbnail(const RgbImage& image, int max_width);

// PNG bytes, base64-encoded (RFC 4648, no line breaks).
std::string EncodePngBase64(const RgbImage& image);

struct SplatOptions {
  // Half-size in pixels of the square splat of a point; 0 = automatic (1 for dense clouds, 2 for sparse ones).
  int radius = 0;
  // Colour of pixels no point covers.
  std::array<uint8_t, 3> background = {32, 32, 36};
  // Points closer than this (camera z) are not drawn.
  double near = 1e-6;
};

// Renders the points' colours as seen by a pinhole camera (its K only; distortion ignored) at `pose`: each
// point covers a square of (2 radius + 1)^2 pixels and the nearest point wins per pixel (z-buffer).
RgbImage SplatPoints(const std::vector<FusedPoint>& points, const Camera& camera, const Pose& pose,
                     const SplatOptions& options = {});

struct PreviewCamera {
  std::string label;
  Camera camera;
  Pose pose;
};

// Two viewpoints that frame the cloud: one from the first view's side, looking at the point the views look at
// (the least-squares intersection of their optical axes; the points' median when the axes are near parallel),
// and one from above at 60 degrees elevation, rotated 90 degrees around the up direction (the views' mean
// "image up"). `views` may be empty (then +Z is up and the points' median is the centre).
std::vector<PreviewCamera> PreviewCameras(const std::vector<FusedPoint>& points, const ViewSet& views, int width,
                                          int height);

struct StageRow {
  std::string name;
  std::string status;  // "ran", "skipped (done before)", "not run"
  double seconds = 0.0;
  std::string detail;  // e.g. "16 of 16 images registered"
};

struct ReportInput {
  std::string title = "MVS2 reconstruction";
  std::string workspace_path;  // a COLMAP dense workspace: images/, sparse/, stereo/, fused.ply
  std::string image_path;      // the input photos, as given
  std::vector<StageRow> stages;
  int num_input_images = 0;
  std::vector<std::string> dropped_images;  // not registered by SfM
  std::vector<std::string> warnings;        // shown as a list (skipped files, downscaled images, ...)
  // Inputs that shaped the result, shown in the summary ({"masks", "DIR: 12 of 12 photos"}, ...).
  std::vector<std::pair<std::string, std::string>> settings;
  // The crop of the cloud, drawn in the interactive view; empty = none.
  Eigen::AlignedBox3d bbox;
  double peak_memory_gb = 0.0;
  double total_seconds = 0.0;
  int thumbnail_width = 192;
  int preview_width = 640;
  int preview_height = 480;
  // The interactive 3D view (report_viewer.h); false leaves only the fixed renderings.
  bool viewer = true;
  ViewerOptions viewer_options;
};

struct ReportSummary {
  int num_views = 0;           // rows written (registered images)
  int num_depth_maps = 0;      // views with a depth map
  size_t num_points = 0;       // points of fused.ply (0 when absent)
  size_t html_bytes = 0;
  ViewerSummary viewer;        // what the interactive view embeds
};

// Reads WORKSPACE/sparse, images/NAME, stereo/depth_maps/NAME.geometric.bin (photometric when absent),
// stereo/confidence_maps/NAME.bin, stereo/occlusion_maps/NAME.bin and fused.ply, and writes `html_path`
// atomically. A missing map shows as a cell saying so (and is counted), never as a broken image.
ReportSummary WriteReport(const std::string& html_path, const ReportInput& input);

// Escapes &, <, >, " and ' for HTML text and attributes.
std::string HtmlEscape(const std::string& text);

}  // namespace report
}  // namespace mvs2
