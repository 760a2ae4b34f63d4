#include "pipelines/synth/writer.h"

#include <algorithm>
#include <iomanip>
#include <sstream>

#include "colmap_plugin/dense_io.h"
#include "colmap_plugin/sparse_model.h"
#include "core/error.h"
#include "core/file_io.h"

namespace mvs2 {
namespace synth {

namespace {

std::string Vec3(const Eigen::Vector3d& v) {
  std::ostringstream out;
  out << std::setprecision(10) << "[" << v.x() << ", " << v.y() << ", " << v.z() << "]";
  return out.str();
}

std::string Quote(const std::string& s) {
  std::string out = "\"";
  for (const char c : s) {
    if (c == '"' || c == '\\') {
      out += '\\';
      out += c;
    } else if (static_cast<unsigned char>(c) < 0x20) {
      char buffer[8];
      std::snprintf(buffer, sizeof(buffer), "\\u%04x", c);
      out += buffer;
    } else {
      out += c;
    }
  }
  return out + "\"";
}

colmap::Reconstruction ToReconstruction(const SynthResult& result) {
  colmap::Reconstruction model;
  model.cameras[1] = result.views.at(0).view.camera;
  for (size_t i = 0; i < result.views.size(); ++i) {
    colmap::Image image;
    image.image_id = static_cast<uint32_t>(i + 1);
    image.name = result.views[i].view.name;
    image.camera_id = 1;
    image.pose = result.views[i].view.pose;
    model.images.push_back(image);
  }
  for (size_t k = 0; k < result.sparse_points.size(); ++k) {
    const SurfacePoint& point = result.sparse_points[k];
    colmap::Point3D point3D;
    point3D.point3D_id = k + 1;
    point3D.xyz = point.xyz;
    point3D.rgb = point.rgb;
    point3D.error = 0.0;
    for (size_t t = 0; t < point.views.size(); ++t) {
      colmap::Image& image = model.images[point.views[t]];
      colmap::Point2D point2D;
      point2D.xy = point.pixels[t];
      point2D.point3D_id = point3D.point3D_id;
      point3D.track.push_back({image.image_id, static_cast<uint32_t>(image.points2D.size())});
      image.points2D.push_back(point2D);
    }
    model.points3D.push_back(std::move(point3D));
  }
  model.Check("synthetic scene");
  return model;
}

}  // namespace

std::string OcclusionMaskName(const std::string& ref_name, const std::string& src_name) {
  return ref_name + "--" + src_name + ".png";
}

std::string SceneJson(const SynthResult& result) {
  const SynthOptions& o = result.options;
  const Scene& scene = *result.scene;
  std::ostringstream j;
  j << std::setprecision(10);
  j << "{\n";
  j << "  \"generator\": \"mvs2 synth\",\n";
  j << "  \"scene\": " << Quote(o.scene) << ",\n";
  j << "  \"camera_path\": " << Quote(o.path) << ",\n";
  j << "  \"seed\": " << o.seed << ",\n";
  j << "  \"num_views\": " << o.num_views << ",\n";
  j << "  \"width\": " << o.width << ",\n";
  j << "  \"height\": " << o.height << ",\n";
  j << "  \"fov_deg\": " << o.fov_deg << ",\n";
  j << "  \"supersample\": " << o.supersample << ",\n";
  j << "  \"shadows\": " << (o.shadows ? "true" : "false") << ",\n";
  j << "  \"brightness_jitter\": " << o.brightness_jitter << ",\n";
  j << "  \"noise_sigma\": " << o.noise_sigma << ",\n";
  if (!o.mesh_path.empty()) j << "  \"mesh_path\": " << Quote(o.mesh_path) << ",\n";
  if (!o.texture_path.empty()) j << "  \"texture_path\": " << Quote(o.texture_path) << ",\n";
  j << "  \"units\": \"scene units; the objects span about " << 2 * scene.object_radius << "\",\n";
  j << "  \"up\": [0, 0, 1],\n";
  j << "  \"bbox\": {\"min\": " << Vec3(scene.roi.min()) << ", \"max\": " << Vec3(scene.roi.max()) << "},\n";
  j << "  \"bbox_arg\": \"" << scene.roi.min().x() << "," << scene.roi.min().y() << "," << scene.roi.min().z() << ","
    << scene.roi.max().x() << "," << scene.roi.max().y() << "," << scene.roi.max().z() << "\",\n";
  j << "  \"scale\": " << scene.roi.diagonal().norm() << ",\n";
  j << "  \"scene_bbox\": {\"min\": " << Vec3(scene.Bounds().min()) << ", \"max\": " << Vec3(scene.Bounds().max()) << "},\n";
  j << "  \"target\": " << Vec3(scene.target) << ",\n";
  j << "  \"object_radius\": " << scene.object_radius << ",\n";
  j << "  \"light\": {\"direction_to_light\": " << Vec3(scene.light_dir) << ", \"ambient\": " << scene.ambient
    << ", \"diffuse\": " << scene.diffuse << "},\n";
  j << "  \"shapes\": [\n";
  for (size_t i = 0; i < scene.size(); ++i) {
    const SceneObject& object = scene.object(i);
    std::string shape = object.shape->ToJson();
    shape.insert(1, "\"role\": \"" + std::string(SurfaceRoleName(object.role)) + "\", ");
    j << "    " << shape << (i + 1 < scene.size() ? ",\n" : "\n");
  }
  j << "  ],\n";
  const Camera& camera = result.views.at(0).view.camera;
  j << "  \"camera\": {\"model\": \"PINHOLE\", \"width\": " << camera.width() << ", \"height\": " << camera.height()
    << ", \"params\": [" << camera.fx() << ", " << camera.fy() << ", " << camera.cx() << ", " << camera.cy() << "]},\n";
  j << "  \"views\": [\n";
  for (size_t i = 0; i < result.views.size(); ++i) {
    const RenderedView& v = result.views[i];
    j << "    {\"name\": " << Quote(v.view.name) << ", \"center\": " << Vec3(v.view.pose.center())
      << ", \"gain\": " << v.gain << ", \"object_fraction\": " << v.object_fraction << "}"
      << (i + 1 < result.views.size() ? ",\n" : "\n");
  }
  j << "  ],\n";
  j << "  \"occlusion_pairs\": [";
  for (size_t i = 0; i < result.occlusions.size(); ++i) {
    const OcclusionMask& m = result.occlusions[i];
    j << (i ? ", " : "") << "[" << Quote(result.views[m.ref].view.name) << ", " << Quote(result.views[m.src].view.name) << "]";
  }
  j << "],\n";
  j << "  \"occlusion_codes\": {\"visible\": " << int(kOccVisible) << ", \"hidden\": " << int(kOccHidden)
    << ", \"outside\": " << int(kOccOutside) << ", \"background\": " << int(kOccBackground) << "},\n";
  j << "  \"num_sparse_points\": " << result.sparse_points.size() << ",\n";
  j << "  \"num_gt_points\": " << result.gt_points.size() << ",\n";
  j << "  \"gt_point_spacing\": " << result.gt_point_spacing << "\n";
  j << "}\n";
  return j.str();
}

void WriteSynthScene(const SynthResult& result, const std::string& dir) {
  MVS2_CHECK(!result.views.empty(), "synth: nothing rendered to write into " << dir);
  for (const char* sub : {"images", "sparse", "gt/depth", "gt/normal", "gt/occlusion"}) CreateDirectories(dir + "/" + sub);

  for (const RenderedView& v : result.views) {
    const int W = v.view.camera.width(), H = v.view.camera.height();
    MVS2_CHECK(v.rgb.size() == static_cast<size_t>(W) * H * 3,
               "synth: view " << v.view.name << " has " << v.rgb.size() << " colour values for " << W << "x" << H);
    RgbImage image(W, H);
    std::copy(v.rgb.begin(), v.rgb.end(), image.data().begin());
    colmap::WriteImage(dir + "/images/" + v.view.name, image);
    colmap::WriteDepthMap(dir + "/gt/depth/" + v.view.name + ".bin", v.depth);
    colmap::WriteNormalMap(dir + "/gt/normal/" + v.view.name + ".bin", v.normal);
  }
  colmap::WriteSparseModel(ToReconstruction(result), dir + "/sparse", colmap::ModelFormat::kBinary);

  std::vector<FusedPoint> points;
  points.reserve(result.gt_points.size());
  for (const SurfacePoint& p : result.gt_points) {
    FusedPoint fused;
    fused.xyz = p.xyz.cast<float>();
    fused.normal = p.normal.cast<float>();
    fused.rgb = p.rgb;
    fused.visibility = p.views;
    points.push_back(std::move(fused));
  }
  colmap::WriteFusedPly(dir + "/gt/points.ply", points);

  std::ostringstream pairs;
  for (const OcclusionMask& m : result.occlusions) {
    const View& ref = result.views[m.ref].view;
    const View& src = result.views[m.src].view;
    const int W = ref.camera.width(), H = ref.camera.height();
    MVS2_CHECK(m.mask.size() == static_cast<size_t>(W) * H,
               "synth: occlusion mask " << ref.name << "/" << src.name << " has " << m.mask.size() << " values for "
                                        << W << "x" << H);
    Mask mask(W, H);
    std::copy(m.mask.begin(), m.mask.end(), mask.data().begin());
    colmap::WriteMask(dir + "/gt/occlusion/" + OcclusionMaskName(ref.name, src.name), mask);
    pairs << ref.name << " " << src.name << "\n";
  }
  WriteTextFileAtomic(dir + "/gt/occlusion/pairs.txt", pairs.str());
  WriteTextFileAtomic(dir + "/scene.json", SceneJson(result));
}

}  // namespace synth
}  // namespace mvs2
