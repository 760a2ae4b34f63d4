#include "pipelines/pipeline/report.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <iomanip>
#include <limits>
#include <sstream>

#include <Eigen/Geometry>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "colmap_plugin/dense_io.h"
#include "colmap_plugin/ply_io.h"
#include "colmap_plugin/sparse_model.h"
#include "core/error.h"
#include "core/file_io.h"
#include "core/progress.h"
#include "core/strings.h"

namespace fs = std::filesystem;

namespace mvs2 {
namespace report {

namespace {

// RgbImage (RGB, interleaved) <-> cv::Mat (BGR), copying.
cv::Mat ToMat(const RgbImage& image) {
  cv::Mat rgb(image.height(), image.width(), CV_8UC3, const_cast<uint8_t*>(image.data().data()));
  cv::Mat bgr;
  cv::cvtColor(rgb, bgr, cv::COLOR_RGB2BGR);
  return bgr;
}

RgbImage FromMat(const cv::Mat& bgr) {
  MVS2_CHECK(bgr.type() == CV_8UC3, "report: expected an 8-bit 3-channel image, got OpenCV type " << bgr.type());
  RgbImage image(bgr.cols, bgr.rows);
  cv::Mat rgb(bgr.rows, bgr.cols, CV_8UC3, image.data().data());
  cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
  return image;
}

// Applies `colormap` to values already scaled to [0, 255]; pixels where `valid` is zero become black.
RgbImage ApplyColorMap(const cv::Mat& scaled, const cv::Mat& valid, int colormap) {
  cv::Mat gray;
  scaled.convertTo(gray, CV_8U);
  cv::Mat colored;
  cv::applyColorMap(gray, colored, colormap);
  colored.setTo(cv::Scalar(0, 0, 0), valid == 0);
  return FromMat(colored);
}

cv::Mat MapToMat(const DepthMap& map) {
  return cv::Mat(map.height(), map.width(), CV_32F, const_cast<float*>(map.data().data())).clone();
}

double Percentile(std::vector<float> values, double q) {
  if (values.empty()) return 0.0;
  const size_t k = std::min(values.size() - 1, static_cast<size_t>(q * (values.size() - 1) + 0.5));
  std::nth_element(values.begin(), values.begin() + k, values.end());
  return values[k];
}

double Median(std::vector<double> values) {
  if (values.empty()) return 0.0;
  const size_t k = values.size() / 2;
  std::nth_element(values.begin(), values.begin() + k, values.end());
  return values[k];
}

}  // namespace

RgbImage ColorizeDepth(const DepthMap& depth, double lo, double hi) {
  MVS2_CHECK(!depth.empty(), "report: cannot colour-map an empty depth map");
  if (lo >= hi) {
    std::vector<float> valid;
    for (float d : depth.data()) {
      if (d > 0 && std::isfinite(d)) valid.push_back(d);
    }
    lo = Percentile(valid, 0.02);
    hi = Percentile(valid, 0.98);
    if (hi <= lo) hi = lo + 1.0;
  }
  const cv::Mat values = MapToMat(depth);
  cv::Mat valid = (values > 0) & (values == values);  // positive and not NaN
  cv::Mat scaled = (values - lo) * (255.0 / (hi - lo));
  cv::threshold(scaled, scaled, 255.0, 255.0, cv::THRESH_TRUNC);
  cv::threshold(scaled, scaled, 0.0, 0.0, cv::THRESH_TOZERO);
  return ApplyColorMap(scaled, valid, cv::COLORMAP_TURBO);
}

RgbImage ColorizeConfidence(const DepthMap& confidence) {
  MVS2_CHECK(!confidence.empty(), "report: cannot colour-map an empty confidence map");
  const cv::Mat values = MapToMat(confidence);
  cv::Mat scaled = values * 255.0;
  cv::threshold(scaled, scaled, 255.0, 255.0, cv::THRESH_TRUNC);
  cv::threshold(scaled, scaled, 0.0, 0.0, cv::THRESH_TOZERO);
  return ApplyColorMap(scaled, cv::Mat(values == values), cv::COLORMAP_VIRIDIS);
}

RgbImage ColorizeOcclusion(const DepthMap& occlusion) {
  MVS2_CHECK(!occlusion.empty(), "report: cannot colour-map an empty occlusion map");
  const cv::Mat values = MapToMat(occlusion);
  // Consistent pixels get a dark purple (INFERNO at 40) rather than black, so they read as "checked, fine".
  cv::Mat scaled = 40.0 + values * 200.0;
  cv::threshold(scaled, scaled, 255.0, 255.0, cv::THRESH_TRUNC);
  return ApplyColorMap(scaled, cv::Mat(values == values), cv::COLORMAP_INFERNO);
}

RgbImage Thumbnail(const RgbImage& image, int max_width) {
  MVS2_CHECK(max_width >= 1, "report: thumbnail width must be positive, got " << max_width);
  if (image.width() <= max_width || image.empty()) return image;
  const int height = std::max(1, static_cast<int>(std::lround(image.height() * double(max_width) / image.width())));
  cv::Mat small;
  cv::resize(ToMat(image), small, cv::Size(max_width, height), 0, 0, cv::INTER_AREA);
  return FromMat(small);
}

std::string EncodePngBase64(const RgbImage& image) {
  MVS2_CHECK(!image.empty(), "report: cannot encode an empty image");
  std::vector<uint8_t> png;
  MVS2_CHECK(cv::imencode(".png", ToMat(image), png), "report: PNG encoding failed for a " << image.width() << "x"
                                                                                          << image.height() << " image");
  return Base64(std::string(png.begin(), png.end()));
}

RgbImage SplatPoints(const std::vector<FusedPoint>& points, const Camera& camera, const Pose& pose,
                     const SplatOptions& options) {
  const int width = camera.width(), height = camera.height();
  MVS2_CHECK(width > 0 && height > 0, "report: splat camera has size " << width << "x" << height);
  int radius = options.radius;
  if (radius <= 0) radius = points.size() * 4 < static_cast<size_t>(width) * height ? 2 : 1;
  RgbImage image(width, height);
  for (int r = 0; r < height; ++r)
    for (int c = 0; c < width; ++c)
      for (int ch = 0; ch < 3; ++ch) image.at(r, c, ch) = options.background[ch];
  std::vector<float> zbuffer(static_cast<size_t>(width) * height, std::numeric_limits<float>::infinity());
  const Eigen::Matrix3d R = pose.R();
  const Eigen::Matrix3d K = camera.K();
  for (const FusedPoint& point : points) {
    const Eigen::Vector3d x = R * point.xyz.cast<double>() + pose.t;
    if (!(x.z() > options.near)) continue;
    // Pixel centres at +0.5 (the sparse convention of Camera::K): pixel (col, row) covers [col, col + 1).
    const double u = K(0, 0) * x.x() / x.z() + K(0, 1) * x.y() / x.z() + K(0, 2);
    const double v = K(1, 1) * x.y() / x.z() + K(1, 2);
    if (!std::isfinite(u) || !std::isfinite(v)) continue;
    const int col = static_cast<int>(std::floor(u)), row = static_cast<int>(std::floor(v));
    if (col < -radius || row < -radius || col >= width + radius || row >= height + radius) continue;
    const float z = static_cast<float>(x.z());
    for (int rr = std::max(0, row - radius); rr <= std::min(height - 1, row + radius); ++rr) {
      for (int cc = std::max(0, col - radius); cc <= std::min(width - 1, col + radius); ++cc) {
        float& best = zbuffer[static_cast<size_t>(rr) * width + cc];
        if (z >= best) continue;
        best = z;
        for (int ch = 0; ch < 3; ++ch) image.at(rr, cc, ch) = point.rgb[ch];
      }
    }
  }
  return image;
}

std::vector<PreviewCamera> PreviewCameras(const std::vector<FusedPoint>& points, const ViewSet& views, int width,
                                          int height) {
  MVS2_CHECK(width >= 16 && height >= 16, "report: preview size must be at least 16x16, got " << width << "x" << height);
  // The up direction: image +Y points down, so "up" is the mean of the views' -Y axes in the world.
  Eigen::Vector3d up = Eigen::Vector3d::Zero();
  for (const View& view : views) up -= view.pose.R().transpose() * Eigen::Vector3d::UnitY();
  up = up.norm() > 1e-9 ? up.normalized() : Eigen::Vector3d::UnitZ();

  // The centre: where the optical axes meet in the least-squares sense, sum (I - d d^T)(x - c) = 0.
  Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
  Eigen::Vector3d b = Eigen::Vector3d::Zero();
  for (const View& view : views) {
    const Eigen::Vector3d d = view.pose.viewing_direction().normalized();
    const Eigen::Matrix3d P = Eigen::Matrix3d::Identity() - d * d.transpose();
    A += P;
    b += P * view.pose.center();
  }
  Eigen::Vector3d centre;
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(A);
  const bool axes_meet = views.size() >= 2 && svd.singularValues()(2) > 1e-3 * svd.singularValues()(0);
  if (axes_meet) {
    centre = A.ldlt().solve(b);
  } else {
    std::vector<double> xs, ys, zs;
    for (const FusedPoint& p : points) {
      xs.push_back(p.xyz.x());
      ys.push_back(p.xyz.y());
      zs.push_back(p.xyz.z());
    }
    centre = Eigen::Vector3d(Median(xs), Median(ys), Median(zs));
  }

  // Distance: the views' median distance to the centre; without views, the points' 80th percentile radius.
  std::vector<double> distances;
  for (const View& view : views) distances.push_back((view.pose.center() - centre).norm());
  double distance = Median(distances);
  if (!(distance > 0)) {
    std::vector<float> radii;
    for (const FusedPoint& p : points) radii.push_back(static_cast<float>((p.xyz.cast<double>() - centre).norm()));
    distance = 2.5 * std::max(1e-3, Percentile(radii, 0.8));
  }

  // A horizontal direction from the centre towards the first view (any horizontal direction without views).
  Eigen::Vector3d side = views.empty() ? up.unitOrthogonal() : Eigen::Vector3d(views[0].pose.center() - centre);
  side -= side.dot(up) * up;
  if (side.norm() < 1e-9 * std::max(1.0, distance)) side = up.unitOrthogonal();
  side.normalize();
  const Eigen::Vector3d side90 = up.cross(side).normalized();

  const double focal = 0.5 * width / std::tan(0.5 * 60.0 * M_PI / 180.0);  // 60 degrees horizontal field of view
  const Camera camera = Camera::Pinhole(width, height, focal, focal, 0.5 * width, 0.5 * height);
  std::vector<PreviewCamera> cameras;
  {
    // From the first view's side, at its height above the centre but at least 20 degrees up.
    Eigen::Vector3d eye;
    if (!views.empty()) {
      eye = views[0].pose.center();
      const Eigen::Vector3d offset = eye - centre;
      const double elevation = std::asin(std::clamp(offset.normalized().dot(up), -1.0, 1.0));
      if (elevation < 20.0 * M_PI / 180.0) {
        const double e = 20.0 * M_PI / 180.0;
        eye = centre + offset.norm() * (std::cos(e) * side + std::sin(e) * up);
      }
    } else {
      const double e = 30.0 * M_PI / 180.0;
      eye = centre + distance * (std::cos(e) * side + std::sin(e) * up);
    }
    cameras.push_back({"from the first view's side", camera, Pose::LookAt(eye, centre, up)});
  }
  {
    const double e = 60.0 * M_PI / 180.0;
    const Eigen::Vector3d eye = centre + distance * (std::cos(e) * side90 + std::sin(e) * up);
    cameras.push_back({"from above (60 degrees), turned 90 degrees", camera, Pose::LookAt(eye, centre, up)});
  }
  return cameras;
}

std::string HtmlEscape(const std::string& text) {
  std::string out;
  out.reserve(text.size());
  for (char c : text) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      case '\'': out += "&#39;"; break;
      default: out += c;
    }
  }
  return out;
}

namespace {

std::string ImgTag(const RgbImage& image, const std::string& alt, const std::string& css_class) {
  return "<img class=\"" + css_class + "\" alt=\"" + HtmlEscape(alt) + "\" width=\"" + std::to_string(image.width()) +
         "\" height=\"" + std::to_string(image.height()) + "\" src=\"data:image/png;base64," + EncodePngBase64(image) +
         "\">";
}

// A thumbnail cell of a map, or a cell that says what is missing.
std::string MapCell(const std::string& path, const std::string& alt, int width,
                    RgbImage (*colorize)(const DepthMap&), int* found) {
  if (!fs::exists(path)) return "<td class=\"missing\">no " + HtmlEscape(alt) + "</td>";
  const DepthMap map = colmap::ReadDepthMap(path);
  if (found != nullptr) ++*found;
  return "<td>" + ImgTag(Thumbnail(colorize(map), width), alt, "map") + "</td>";
}

RgbImage ColorizeDepthDefault(const DepthMap& depth) { return ColorizeDepth(depth); }

const char kStyle[] = R"(
body{font-family:sans-serif;margin:1.5em;background:#fafafa;color:#222}
h1{font-size:1.5em}h2{font-size:1.2em;margin-top:1.5em}
table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:4px 8px;text-align:left;vertical-align:top}
th{background:#eee}.num{text-align:right}.missing{color:#a00;font-style:italic}
.views td{padding:2px}.views img{display:block}.previews figure{display:inline-block;margin:0 1em 1em 0}
.warn{color:#850}
.viewer{position:relative;max-width:1100px;background:#202024}.viewer canvas{display:block;outline:none}
#viewer-status{position:absolute;left:1em;top:1em;color:#eee}#viewer-controls{margin:.5em 0}
#viewer-controls label{margin-right:1em}.viewer-camera img{margin:.3em .5em .3em 0;vertical-align:top}
.credits{margin:.5em 0;font-size:.85em}.credits pre{white-space:pre-wrap}
)";

}  // namespace

ReportSummary WriteReport(const std::string& html_path, const ReportInput& input) {
  const fs::path ws(input.workspace_path);
  const colmap::Reconstruction model = colmap::ReadSparseModel((ws / "sparse").string());
  const ViewSet views = colmap::ToViewSet(model);
  ReportSummary summary;
  summary.num_views = static_cast<int>(views.size());

  std::ostringstream html;
  html << std::fixed << std::setprecision(1);
  html << "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>" << HtmlEscape(input.title)
       << "</title><style>" << kStyle << "</style></head><body>\n";
  html << "<h1>" << HtmlEscape(input.title) << "</h1>\n";
  html << "<p>Photos: <code>" << HtmlEscape(input.image_path) << "</code>; workspace: <code>"
       << HtmlEscape(input.workspace_path) << "</code></p>\n";

  // Fused cloud first, so the summary can count its points.
  const std::string fused_path = (ws / "fused.ply").string();
  std::vector<FusedPoint> points;
  if (fs::exists(fused_path)) points = colmap::ReadFusedPly(fused_path);
  summary.num_points = points.size();

  html << "<h2>Summary</h2>\n<table id=\"summary\">"
       << "<tr><th>registered images</th><td class=\"num\" id=\"registered\">" << views.size() << " of "
       << input.num_input_images << "</td></tr>"
       << "<tr><th>fused points</th><td class=\"num\" id=\"points\">" << points.size() << "</td></tr>"
       << "<tr><th>total time</th><td class=\"num\">" << HtmlEscape(Progress::FormatDuration(input.total_seconds))
       << "</td></tr>"
       << "<tr><th>peak memory</th><td class=\"num\">" << std::setprecision(2) << input.peak_memory_gb
       << " GB</td></tr>";
  for (const auto& setting : input.settings) {
    html << "<tr><th>" << HtmlEscape(setting.first) << "</th><td>" << HtmlEscape(setting.second) << "</td></tr>";
  }
  html << "</table>\n"
       << std::setprecision(1);
  if (!input.dropped_images.empty()) {
    html << "<p class=\"warn\">Not registered by SfM (" << input.dropped_images.size() << "):";
    for (const std::string& name : input.dropped_images) html << " <code>" << HtmlEscape(name) << "</code>";
    html << "</p>\n";
  }
  if (!input.warnings.empty()) {
    html << "<h2>Notes and warnings</h2>\n<ul>";
    for (const std::string& w : input.warnings) html << "<li class=\"warn\">" << HtmlEscape(w) << "</li>";
    html << "</ul>\n";
  }

  html << "<h2>Stages</h2>\n<table id=\"stages\"><tr><th>stage</th><th>status</th><th>time</th><th>result</th></tr>";
  for (const StageRow& stage : input.stages) {
    html << "<tr><td>" << HtmlEscape(stage.name) << "</td><td>" << HtmlEscape(stage.status) << "</td><td class=\"num\">"
         << HtmlEscape(Progress::FormatDuration(stage.seconds)) << "</td><td>" << HtmlEscape(stage.detail)
         << "</td></tr>";
  }
  html << "</table>\n";

  // The two viewpoints of the fixed renderings; the interactive view opens from the first.
  const std::vector<PreviewCamera> previews =
      PreviewCameras(points, views, input.preview_width, input.preview_height);
  if (input.viewer) {
    ViewerInput viewer;
    viewer.points = &points;
    viewer.views = &views;
    viewer.bbox = input.bbox;
    colmap::PlyMesh mesh;
    const fs::path mesh_path = ws / "meshed-poisson.ply";
    if (fs::exists(mesh_path)) {
      mesh = colmap::ReadPlyMesh(mesh_path.string());
      viewer.mesh = &mesh;
    }
    viewer.eye = previews.front().pose.center();
    const Eigen::Vector3d forward = previews.front().pose.viewing_direction();
    viewer.up = -previews.front().pose.R().row(1).transpose();
    // The target: where the cloud's centre is along the preview's line of sight.
    Eigen::AlignedBox3d box;
    for (const FusedPoint& p : points) box.extend(p.xyz.cast<double>());
    for (const View& view : views) {
      if (points.empty()) box.extend(view.pose.center());
    }
    const double along = box.isEmpty() ? 1.0 : std::max(1e-6, (box.center() - viewer.eye).dot(forward));
    viewer.target = viewer.eye + along * forward;
    // A little behind the first preview's eye, so a camera standing there shows as a frustum, not as a frame
    // around the whole canvas.
    viewer.eye = viewer.target - 1.3 * along * forward;
    html << ViewerHtml(viewer, input.viewer_options, &summary.viewer);
  }

  html << "<h2>Fused cloud" << (input.viewer ? ": fixed renderings" : "") << "</h2>\n";
  if (points.empty()) {
    html << "<p class=\"missing\">no fused points" << (fs::exists(fused_path) ? "" : " (fused.ply not written yet)")
         << "</p>\n";
  } else {
    html << "<div class=\"previews\">";
    int k = 0;
    for (const PreviewCamera& camera : previews) {
      html << "<figure>" << ImgTag(SplatPoints(points, camera.camera, camera.pose), "fused cloud " + camera.label,
                                   "preview preview" + std::to_string(k++))
           << "<figcaption>" << HtmlEscape(camera.label) << "</figcaption></figure>";
    }
    html << "</div>\n";
  }

  html << "<h2>Views</h2>\n<table class=\"views\" id=\"views\"><tr><th>image</th><th>photo</th><th>depth</th>"
          "<th>confidence</th><th>occlusion</th></tr>\n";
  std::vector<const View*> by_name;
  for (const View& view : views) by_name.push_back(&view);
  std::sort(by_name.begin(), by_name.end(), [](const View* a, const View* b) { return a->name < b->name; });
  for (const View* view_ptr : by_name) {
    const View& view = *view_ptr;
    html << "<tr class=\"view\" data-name=\"" << HtmlEscape(view.name) << "\"><td>" << HtmlEscape(view.name)
         << "</td>";
    const std::string image_file = (ws / "images" / view.name).string();
    if (fs::exists(image_file)) {
      html << "<td>" << ImgTag(Thumbnail(colmap::ReadImage(image_file), input.thumbnail_width), "photo " + view.name,
                               "photo")
           << "</td>";
    } else {
      html << "<td class=\"missing\">no image</td>";
    }
    std::string depth_file = colmap::MapPath(ws.string(), view.name, colmap::MapKind::kDepth, "geometric");
    if (!fs::exists(depth_file)) depth_file = colmap::MapPath(ws.string(), view.name, colmap::MapKind::kDepth, "photometric");
    html << MapCell(depth_file, "depth map", input.thumbnail_width, ColorizeDepthDefault, &summary.num_depth_maps);
    html << MapCell((ws / "stereo" / "confidence_maps" / (view.name + ".bin")).string(), "confidence map",
                    input.thumbnail_width, ColorizeConfidence, nullptr);
    html << MapCell((ws / "stereo" / "occlusion_maps" / (view.name + ".bin")).string(), "occlusion map",
                    input.thumbnail_width, ColorizeOcclusion, nullptr);
    html << "</tr>\n";
  }
  html << "</table>\n";
  html << "<p>Depth: TURBO colour map from near (blue) to far (red) between each view's 2nd and 98th percentile, "
          "black = no depth. Confidence: VIRIDIS, 0 (purple) to 1 (yellow). Occlusion: bright = failed the "
          "cross-view check.</p>\n";
  // Marks the page as fully decoded once every embedded image has loaded (what the headless-browser test reads).
  html << "<script>window.addEventListener('load',function(){var imgs=document.images,ok=0;"
          "for(var i=0;i<imgs.length;++i){if(imgs[i].complete&&imgs[i].naturalWidth>0)++ok;}"
          "document.body.setAttribute('data-images-loaded',ok+'/'+imgs.length);});</script>\n";
  html << "</body></html>\n";
  const std::string text = html.str();
  summary.html_bytes = text.size();
  WriteTextFileAtomic(html_path, text);
  return summary;
}

}  // namespace report
}  // namespace mvs2
