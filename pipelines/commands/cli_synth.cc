// `mvs2 synth`: render a synthetic scene with exact ground truth (see pipelines/synth/writer.h for the layout).
#include <iostream>
#include <string>

#include <boost/program_options.hpp>

#include "core/error.h"
#include "pipelines/commands/command.h"
#include "pipelines/synth/render.h"
#include "pipelines/synth/writer.h"

namespace po = boost::program_options;

namespace mvs2 {
namespace cli {
namespace {

int RunSynth(int argc, char** argv) {
  synth::SynthOptions o;
  std::string out;
  bool quiet = false;
  po::options_description options("Options");
  // clang-format off
  options.add_options()
      ("out", po::value<std::string>(&out)->required(), "output folder")
      ("scene", po::value<std::string>(&o.scene)->default_value(o.scene), "objects, blocks, terrain or mesh")
      ("mesh", po::value<std::string>(&o.mesh_path), "scene mesh: the OBJ file (e.g. ../shared/data/meshes/spot/spot_triangulated.obj)")
      ("texture", po::value<std::string>(&o.texture_path), "scene mesh: its texture image (needs UVs in the OBJ)")
      ("path", po::value<std::string>(&o.path)->default_value(o.path), "camera path: ring, hemisphere, forward or street (a line of cameras looking sideways at the scene's objects "
       "repeated along it, a fixed step apart: more views make a longer street)")
      ("views", po::value<int>(&o.num_views)->default_value(o.num_views), "number of views")
      ("width", po::value<int>(&o.width)->default_value(o.width), "image width")
      ("height", po::value<int>(&o.height)->default_value(o.height), "image height")
      ("fov", po::value<double>(&o.fov_deg)->default_value(o.fov_deg), "horizontal field of view, degrees")
      ("distance_factor", po::value<double>(&o.distance_factor)->default_value(o.distance_factor),
       "camera distance in object radii; 0 = frame the objects")
      ("elevation", po::value<double>(&o.elevation_deg)->default_value(o.elevation_deg), "ring/forward/street elevation, degrees")
      ("seed", po::value<uint64_t>(&o.seed)->default_value(o.seed), "random seed (textures, layout, gains, noise)")
      ("supersample", po::value<int>(&o.supersample)->default_value(o.supersample), "N x N rays per pixel")
      ("shadows", po::value<bool>(&o.shadows)->default_value(o.shadows), "cast shadows (1/0)")
      ("brightness_jitter", po::value<double>(&o.brightness_jitter)->default_value(o.brightness_jitter),
       "per-view gain drawn from [1-j, 1+j]")
      ("noise_sigma", po::value<double>(&o.noise_sigma)->default_value(o.noise_sigma), "Gaussian image noise, 8-bit levels")
      ("sparse_points", po::value<int>(&o.num_sparse_points)->default_value(o.num_sparse_points),
       "candidate points of the sparse model")
      ("gt_points", po::value<int>(&o.num_gt_points)->default_value(o.num_gt_points),
       "candidate dense samples of gt/points.ply")
      ("occlusion_neighbors", po::value<int>(&o.occlusion_neighbors)->default_value(o.occlusion_neighbors),
       "occlusion masks per view, against its nearest views")
      ("num_threads", po::value<int>(&o.num_threads)->default_value(o.num_threads), "-1 = all cores")
      ("quiet", po::bool_switch(&quiet), "no progress lines");
  // clang-format on
  po::variables_map vm;
  if (!ParseCommandLine(argc, argv,
                        "Usage: mvs2 synth --out DIR [--scene objects|blocks|terrain|mesh] [--path ring|hemisphere|forward|street] ...\n"
                        "Renders a synthetic scene with exact cameras, sparse points, depth, normals, dense surface\n"
                        "samples and occlusion masks. With no other flags: the 16-view 640x480 demo ring.",
                        options, vm)) {
    return 0;
  }
  o.verbose = !quiet;
  const synth::SynthResult result = synth::RenderScene(o);
  synth::WriteSynthScene(result, out);
  std::cout << "synth: wrote " << out << ": scene " << o.scene << ", " << result.views.size() << " views " << o.width
            << "x" << o.height << " (" << o.path << "), " << result.sparse_points.size() << " sparse points, "
            << result.gt_points.size() << " ground-truth points, " << result.occlusions.size()
            << " occlusion masks; render " << result.render_seconds << " s, total " << result.total_seconds << " s"
            << std::endl;
  return 0;
}

}  // namespace

MVS2_COMMAND("synth", "render a synthetic scene with exact ground truth", RunSynth);

}  // namespace cli
}  // namespace mvs2
