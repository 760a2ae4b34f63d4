// `mvs2 eval depth` and `mvs2 eval cloud`: score depth maps and point clouds against exact ground truth.
#include <cstdint>
#include <filesystem>
#include <iostream>
#include <string>
#include <vector>

#include <boost/program_options.hpp>

#include "core/error.h"
#include "core/file_io.h"
#include "pipelines/commands/command.h"
#include "pipelines/eval/cloud.h"
#include "pipelines/eval/depth.h"

namespace po = boost::program_options;

namespace mvs2 {
namespace cli {
namespace {

const char* const kUsage =
    "Usage: mvs2 eval depth --gt SYNTH_DIR --pred WORKSPACE [--type geometric|photometric] [--json PATH|-]\n"
    "       mvs2 eval cloud --gt POINTS.ply --pred FUSED.ply [--tau T ...] [--bbox x0,y0,z0,x1,y1,z1|scene.json]\n"
    "                       [--json PATH|-]";

// The table on stdout, and the JSON into `json` ("-" = the JSON on stdout instead of the table).
void Report(const std::string& table, const std::string& json_text, const std::string& json) {
  if (json == "-") {
    std::cout << json_text;
    return;
  }
  std::cout << table;
  if (!json.empty()) {
    WriteTextFileAtomic(json, json_text);
    std::cout << "wrote " << json << std::endl;
  }
}

// --bbox takes the six numbers or a scene.json written by mvs2 synth (its "bbox_arg"). The file is bounded
// before it is read (mvs2 synth writes a few hundred KB at most) and so is the entry (six numbers), so that a
// wrong file is one short line naming it, not its contents echoed.
constexpr uintmax_t kMaxSceneJsonBytes = 64 << 20;
constexpr size_t kMaxBoxTextBytes = 1024;

Eigen::AlignedBox3d BoxArgument(const std::string& value) {
  if (value.size() > 5 && value.compare(value.size() - 5, 5, ".json") == 0) {
    std::error_code ec;
    const uintmax_t size = std::filesystem::file_size(value, ec);
    MVS2_CHECK(!ec, value << ": cannot read the scene.json for --bbox: " << ec.message());
    MVS2_CHECK(size <= kMaxSceneJsonBytes, value << ": " << size << " bytes, more than the "
                                                 << (kMaxSceneJsonBytes >> 20) << " MB a scene.json of mvs2 synth can be");
    const std::string text = ReadFile(value);
    const std::string key = "\"bbox_arg\": \"";
    const size_t start = text.find(key);
    MVS2_CHECK(start != std::string::npos, value << ": no \"bbox_arg\" entry (expected a scene.json of mvs2 synth)");
    const size_t end = text.find('"', start + key.size());
    MVS2_CHECK(end != std::string::npos, value << ": unterminated \"bbox_arg\" entry");
    const size_t length = end - start - key.size();
    MVS2_CHECK(length <= kMaxBoxTextBytes, value << ": \"bbox_arg\" is " << length << " characters long, more than six "
                                                 << "numbers take (" << kMaxBoxTextBytes << ")");
    try {
      return eval::ParseBox(text.substr(start + key.size(), length));
    } catch (const Error& e) {
      MVS2_THROW(value << ": bad \"bbox_arg\": " << e.what());
    }
  }
  return eval::ParseBox(value);
}

int RunEvalDepth(int argc, char** argv) {
  std::string gt, pred, json;
  eval::DepthEvalOptions o;
  po::options_description options("Options");
  options.add_options()
      ("gt", po::value<std::string>(&gt)->required(), "mvs2 synth output folder (sparse/, gt/depth/)")
      ("pred", po::value<std::string>(&pred)->required(), "COLMAP dense workspace (stereo/depth_maps/)")
      ("type", po::value<std::string>(&o.type)->default_value(o.type), "geometric or photometric")
      ("skip_missing", po::bool_switch(&o.skip_missing), "leave out views without a prediction instead of failing")
      ("json", po::value<std::string>(&json), "also write the metrics as JSON to this file ('-' = stdout only)");
  po::variables_map vm;
  if (!ParseCommandLine(argc, argv, kUsage, options, vm)) return 0;
  const eval::DepthEvalResult result = eval::EvaluateDepth(gt, pred, o);
  Report(eval::FormatDepthTable(result), eval::DepthEvalJson(result), json);
  return 0;
}

int RunEvalCloud(int argc, char** argv) {
  std::string gt, pred, json, bbox;
  eval::CloudEvalOptions o;
  po::options_description options("Options");
  options.add_options()
      ("gt", po::value<std::string>(&gt)->required(), "ground-truth point cloud (PLY), e.g. SYNTH_DIR/gt/points.ply")
      ("pred", po::value<std::string>(&pred)->required(), "predicted point cloud (PLY), e.g. fused.ply")
      ("tau", po::value<std::vector<double>>(&o.taus)->multitoken(),
       "thresholds in scene units (default: fractions of the truth's bounding-box diagonal)")
      ("tau_fraction", po::value<std::vector<double>>(&o.tau_fractions)->multitoken(),
       "thresholds as fractions of the diagonal (default 0.002 0.005 0.01 0.02)")
      ("bbox", po::value<std::string>(&bbox), "crop both clouds: x0,y0,z0,x1,y1,z1 or a scene.json of mvs2 synth")
      ("num_threads", po::value<int>(&o.num_threads)->default_value(o.num_threads), "-1 = all cores")
      ("json", po::value<std::string>(&json), "also write the metrics as JSON to this file ('-' = stdout only)");
  po::variables_map vm;
  if (!ParseCommandLine(argc, argv, kUsage, options, vm)) return 0;
  if (!bbox.empty()) {
    o.crop = true;
    o.bbox = BoxArgument(bbox);
  }
  const eval::CloudEvalResult result = eval::EvaluateCloudFiles(gt, pred, o);
  Report(eval::FormatCloudTable(result), eval::CloudEvalJson(result), json);
  return 0;
}

int RunEval(int argc, char** argv) {
  const std::string what = argc >= 2 ? argv[1] : "";
  if (what == "depth") return RunEvalDepth(argc - 1, argv + 1);
  if (what == "cloud") return RunEvalCloud(argc - 1, argv + 1);
  if (what == "--help" || what == "-h" || what == "help") {
    std::cout << kUsage << "\nRun mvs2 eval depth --help or mvs2 eval cloud --help for the options." << std::endl;
    return 0;
  }
  std::cerr << "error: mvs2 eval: expected 'depth' or 'cloud', got '" << what << "'\n" << kUsage << std::endl;
  return 2;
}

}  // namespace

MVS2_COMMAND("eval", "score depth maps (eval depth) or point clouds (eval cloud) against ground truth", RunEval);

}  // namespace cli
}  // namespace mvs2
