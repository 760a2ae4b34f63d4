#include "pipelines/synth/workspace.h"

#include <algorithm>
#include <filesystem>
#include <random>

#include "colmap_plugin/dense_io.h"
#include "colmap_plugin/sparse_model.h"
#include "core/depth_geometry.h"
#include "core/error.h"
#include "core/file_io.h"

namespace fs = std::filesystem;

namespace mvs2 {

namespace {

void CopyFolder(const std::string& from, const std::string& to) {
  MVS2_CHECK(fs::is_directory(from), from << ": folder not found (is this a mvs2 synth scene?)");
  std::error_code ec;
  fs::remove_all(to, ec);
  fs::copy(from, to, fs::copy_options::recursive, ec);
  MVS2_CHECK(!ec, "cannot copy " << from << " to " << to << ": " << ec.message());
}

}  // namespace

void MakeWorkspaceFromSynth(const std::string& synth_dir, const std::string& workspace,
                            const MapPerturbation& perturbation, const std::string& type) {
  const colmap::Reconstruction model = colmap::ReadSparseModel(synth_dir + "/sparse");
  CreateDirectories(workspace + "/stereo/depth_maps");
  CreateDirectories(workspace + "/stereo/normal_maps");
  CopyFolder(synth_dir + "/images", workspace + "/images");
  CopyFolder(synth_dir + "/sparse", workspace + "/sparse");
  std::mt19937_64 rng(perturbation.seed);
  std::normal_distribution<double> gauss(0.0, 1.0);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::vector<std::string> names;
  for (const colmap::Image& image : model.images) {
    names.push_back(image.name);
    DepthMap depth = colmap::ReadDepthMap(synth_dir + "/gt/depth/" + image.name + ".bin");
    NormalMap normals = colmap::ReadNormalMap(synth_dir + "/gt/normal/" + image.name + ".bin");
    if (perturbation.Enabled()) {
      std::vector<float> valid;
      for (float d : depth.data())
        if (d > 0) valid.push_back(d);
      MVS2_CHECK(!valid.empty(), synth_dir << "/gt/depth/" << image.name << ".bin: no valid depth");
      std::nth_element(valid.begin(), valid.begin() + valid.size() / 2, valid.end());
      const double median = valid[valid.size() / 2];
      for (float& d : depth.data()) {
        if (d <= 0) continue;
        if (unit(rng) < perturbation.outlier_fraction) {
          d = static_cast<float>(median * (0.5 + 1.5 * unit(rng)));
        } else {
          d = static_cast<float>(d * (1.0 + perturbation.relative_noise * gauss(rng)));
        }
      }
      if (perturbation.normals_from_depth) normals = NormalsFromDepth(depth, model.cameras.at(image.camera_id));
    }
    colmap::WriteDepthMap(colmap::MapPath(workspace, image.name, colmap::MapKind::kDepth, type), depth);
    colmap::WriteNormalMap(colmap::MapPath(workspace, image.name, colmap::MapKind::kNormal, type), normals);
  }
  colmap::WriteFusionConfig(workspace + "/stereo/fusion.cfg", names);
}

}  // namespace mvs2
