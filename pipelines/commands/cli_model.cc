// `mvs2 model_converter` and `mvs2 model_info`: COLMAP sparse models from the command line.
#include <iostream>
#include <string>

#include <boost/program_options.hpp>

#include "colmap_plugin/model_stats.h"
#include "colmap_plugin/sparse_model.h"
#include "core/error.h"
#include "pipelines/commands/command.h"

namespace po = boost::program_options;

namespace mvs2 {
namespace cli {
namespace {

int RunModelConverter(int argc, char** argv) {
  std::string input_path, output_path, output_type;
  po::options_description options("Options");
  options.add_options()
      ("input_path", po::value<std::string>(&input_path)->required(), "sparse model folder (or its parent of 0/)")
      ("output_path", po::value<std::string>(&output_path)->required(),
       "output folder (BIN, TXT) or .ply file (PLY)")
      ("output_type", po::value<std::string>(&output_type)->required(), "BIN, TXT or PLY");
  po::variables_map vm;
  if (!ParseCommandLine(argc, argv, "Usage: mvs2 model_converter --input_path DIR --output_path OUT --output_type BIN|TXT|PLY",
             options, vm)) {
    return 0;
  }
  colmap::ConvertModel(input_path, output_path, colmap::ParseConvertType(output_type));
  std::cout << "wrote " << output_type << " model to " << output_path << std::endl;
  return 0;
}

int RunModelInfo(int argc, char** argv) {
  std::string input_path;
  colmap::DepthRangeOptions depth_options;
  po::options_description options("Options");
  options.add_options()
      ("input_path", po::value<std::string>(&input_path)->required(), "sparse model folder (or its parent of 0/)")
      ("DepthRange.low_percentile", po::value<double>(&depth_options.low_percentile)->default_value(
           depth_options.low_percentile), "percentile of the point depths taken as the near bound")
      ("DepthRange.high_percentile", po::value<double>(&depth_options.high_percentile)->default_value(
           depth_options.high_percentile), "percentile of the point depths taken as the far bound")
      ("DepthRange.margin", po::value<double>(&depth_options.margin)->default_value(depth_options.margin),
       "relative widening of the range on both sides")
      ("DepthRange.min_num_points", po::value<int>(&depth_options.min_num_points)->default_value(
           depth_options.min_num_points), "fewer points than this gives the fallback range and a warning");
  po::variables_map vm;
  if (!ParseCommandLine(argc, argv, "Usage: mvs2 model_info --input_path DIR", options, vm)) return 0;
  const colmap::ModelStats stats = colmap::ComputeModelStats(colmap::ReadSparseModel(input_path), depth_options);
  std::cout << colmap::FormatModelStats(stats);
  return 0;
}

}  // namespace

MVS2_COMMAND("model_converter", "convert a COLMAP sparse model between BIN, TXT and PLY", RunModelConverter);
MVS2_COMMAND("model_info", "print counts, cameras, track lengths and depth ranges of a sparse model",
             RunModelInfo);

}  // namespace cli
}  // namespace mvs2
