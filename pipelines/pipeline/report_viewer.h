// The interactive 3D view of report.html: fused.ply (a random subset of at most `max_points` points), the mesh
// when there is one (simplified to at most `max_triangles` triangles), and the cameras as frusta, drawn by
// viewer/viewer.js on the pinned three.js, both inlined into the page (no network, no file beside it). The
// data goes in as base64 binary: positions quantized to 16 bits per axis over the scene's bounding cube,
// colours, normals and view counts in a byte or three.
//
// Torch-free and OpenCV-free.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "colmap_plugin/ply_io.h"
#include "core/point_cloud.h"
#include "core/view.h"

#include <Eigen/Geometry>

namespace mvs2 {
namespace report {

struct ViewerOptions {
  size_t max_points = 500000;
  size_t max_triangles = 200000;
  uint64_t seed = 1;  // of the point subset: the same cloud gives the same page
};

struct ViewerInput {
  const std::vector<FusedPoint>* points = nullptr;
  const colmap::PlyMesh* mesh = nullptr;  // null or empty: no mesh
  const ViewSet* views = nullptr;
  // The view the page opens with (the report's first preview).
  Eigen::Vector3d eye = Eigen::Vector3d(0, 0, -1);
  Eigen::Vector3d target = Eigen::Vector3d::Zero();
  Eigen::Vector3d up = Eigen::Vector3d(0, -1, 0);
  // The crop box of the fusion, drawn as a wire box; empty = none.
  Eigen::AlignedBox3d bbox;
};

struct ViewerSummary {
  size_t points_total = 0, points_shown = 0;
  size_t triangles_total = 0, triangles_shown = 0;
  size_t data_bytes = 0;  // the embedded cloud and mesh, before base64
};

// `count` distinct indices of [0, n), sorted, drawn uniformly with `seed` (all of them when count >= n).
std::vector<size_t> RandomSubset(size_t n, size_t count, uint64_t seed);

// Vertex clustering (Rossignac and Borrel): vertices are merged per cell of a cubic grid, triangles that
// collapse are dropped, and the grid coarsens by factors of 1.25 until at most `max_triangles` remain. A merged
// vertex is its cell's mean position and colour. A mesh that fits is returned unchanged.
colmap::PlyMesh SimplifyMesh(const colmap::PlyMesh& mesh, size_t max_triangles);

// JSON string literal (quotes included), safe inside a <script> element: '<' is written as \u003c.
std::string JsonString(const std::string& text);

// The viewer's <section>: the canvas, its controls, the data and the scripts.
std::string ViewerHtml(const ViewerInput& input, const ViewerOptions& options, ViewerSummary* summary);

}  // namespace report
}  // namespace mvs2
