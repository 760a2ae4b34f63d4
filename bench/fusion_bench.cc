// Fusion benchmark: `colmap stereo_fusion` against `mvs2 stereo_fusion` on the same depth and normal maps of
// rendered scenes (exact maps, and exact plus noise and outliers), scored with the cloud metrics of
// `mvs2 eval cloud` against the scene's dense ground truth. Prints a markdown table and, with --docs, writes it
// into that file's "Fusion" section.
//
//   build/bench/fusion_bench [--work DIR] [--threads 2] [--scenes "objects/ring/16 blocks/ring/8"]
//                            [--width 640] [--height 480] [--repeat 1] [--docs docs/BENCHMARKS.md]
//
// With --repeat N every program runs N times and the fastest run counts (the machine is shared: the fastest
// run is the one least disturbed). The start-up cost of each program (`mvs2 --help`, `colmap help`) is
// measured the same way and reported under the table.

#include <algorithm>
#include <cmath>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <sstream>

#include <boost/program_options.hpp>

#include "colmap_plugin/colmap_runner.h"
#include "core/error.h"
#include "bench/bench_docs.h"
#include "core/file_io.h"
#include "core/startup.h"
#include "core/strings.h"
#include "pipelines/eval/cloud.h"
#include "pipelines/synth/render.h"
#include "pipelines/synth/workspace.h"
#include "pipelines/synth/writer.h"

namespace fs = std::filesystem;
namespace po = boost::program_options;

namespace mvs2 {
namespace {

struct Measured {
  double seconds = 0;
  double peak_mb = 0;
  double cpu_seconds = 0;  // user + system, all threads
};

// Runs a program with its output to `log` (colmap_plugin's runner), and measures its wall time and peak resident
// memory. The peak comes from GNU time (a small parent): the rusage of a child forked from this process would
// count the pages it shares with us, the rendered scene included.
Measured RunMeasured(const std::vector<std::string>& argv, const std::string& log) {
  const std::string rss_file = log + ".rss";
  std::vector<std::string> args = {"-f", "%M %U %S", "-o", rss_file};
  args.insert(args.end(), argv.begin(), argv.end());
  const colmap::ColmapRunResult run = colmap::RunLogged("/usr/bin/time", args, log);
  MVS2_CHECK(run.exit_code == 0, argv[0] << " " << (argv.size() > 1 ? argv[1] : "") << " failed (is /usr/bin/time "
                                         << "installed? scripts/install_deps.sh installs it); see " << log << ":\n"
                                         << colmap::TailOfFile(log, 15));
  Measured m;
  m.seconds = run.seconds;
  std::istringstream usage(ReadFile(rss_file));
  double rss_kb = 0, user = 0, system = 0;
  MVS2_CHECK(static_cast<bool>(usage >> rss_kb >> user >> system),
             rss_file << ": expected 'KB user system' from GNU time");
  m.peak_mb = rss_kb / 1024.0;
  m.cpu_seconds = user + system;
  return m;
}

// The fastest of `repeat` runs (its peak memory with it).
Measured RunFastest(const std::vector<std::string>& argv, const std::string& log, int repeat) {
  Measured best;
  for (int k = 0; k < repeat; ++k) {
    const Measured m = RunMeasured(argv, log);
    if (k == 0 || m.seconds < best.seconds) best = m;
  }
  return best;
}

struct Row {
  std::string scene, variant, method;
  Measured run;
  size_t points = 0;
  eval::CloudEvalResult eval;
};

std::string Fixed(double v, int digits) {
  std::ostringstream out;
  out << std::fixed << std::setprecision(digits) << v;
  return out.str();
}

int Main(int argc, char** argv) {
  InitProcess();
  std::string work, docs;
  int threads = 2, repeat = 1;
  // A dense ring, where every surface is seen by many views, and a sparse one, where much is seen by two or three.
  std::string scene_list = "objects/ring/16 blocks/ring/8";
  synth::SynthOptions synth_options;
  synth_options.verbose = false;
  po::options_description desc("fusion_bench");
  desc.add_options()("help,h", "help")("work", po::value(&work), "scratch folder, kept (default: a fresh temporary one, removed at the end)")(
      "threads", po::value(&threads)->default_value(threads), "threads for both fusions")(
      "repeat", po::value(&repeat)->default_value(repeat), "runs per program; the fastest counts")(
      "scenes", po::value(&scene_list)->default_value(scene_list),
      "scenes as KIND/PATH/VIEWS (mvs2 synth --scene, --path, --views), separated by spaces")(      "width", po::value(&synth_options.width)->default_value(synth_options.width), "image width")(
      "height", po::value(&synth_options.height)->default_value(synth_options.height), "image height")(
      "docs", po::value(&docs), "markdown file whose Fusion section is replaced by the table");
  po::variables_map vm;
  po::store(po::parse_command_line(argc, argv, desc), vm);
  if (vm.count("help")) {
    std::cout << desc << "\n";
    return 0;
  }
  po::notify(vm);
  MVS2_CHECK(repeat >= 1, "fusion_bench: --repeat must be at least 1, got " << repeat);
  const std::string self_dir = fs::canonical("/proc/self/exe").parent_path().string();
  const std::string mvs2_binary = (fs::path(self_dir) / ".." / "pipelines" / "mvs2").lexically_normal().string();
  const std::string colmap_binary = colmap::FindColmapBinary();

  const bench::ScratchDir scratch("fusion_bench", work);
  work = scratch.path();
  struct SceneSpec {
    std::string kind, path;
    int views = 0;
    std::string Label() const { return kind + ", " + path + " of " + std::to_string(views); }
  };
  std::vector<SceneSpec> specs;
  {
    std::istringstream in(scene_list);
    for (std::string item; in >> item;) {
      SceneSpec spec;
      const size_t a = item.find('/'), b = item.rfind('/');
      MVS2_CHECK(a != std::string::npos && b > a, "fusion_bench: --scenes item '" << item << "' is not KIND/PATH/VIEWS");
      spec.kind = item.substr(0, a);
      spec.path = item.substr(a + 1, b - a - 1);
      spec.views = std::stoi(item.substr(b + 1));
      specs.push_back(spec);
    }
    MVS2_CHECK(!specs.empty(), "fusion_bench: --scenes is empty");
  }
  std::vector<Row> rows;
  std::vector<std::string> diagonals;
  for (size_t sc = 0; sc < specs.size(); ++sc) {
    synth_options.scene = specs[sc].kind;
    synth_options.path = specs[sc].path;
    synth_options.num_views = specs[sc].views;
    const std::string synth_dir = work + "/scene" + std::to_string(sc);
    std::cout << "rendering " << synth_options.scene << " (" << synth_options.num_views << " views, "
              << synth_options.width << "x" << synth_options.height << ")" << std::endl;
    const synth::SynthResult scene = synth::RenderScene(synth_options);
    synth::WriteSynthScene(scene, synth_dir);

    eval::CloudEvalOptions eval_options;
    eval_options.crop = true;
    eval_options.bbox = scene.scene->roi;
    const std::vector<Eigen::Vector3f> gt = eval::ReadPointCloud(synth_dir + "/gt/points.ply");

    struct Variant {
      std::string name;
      double noise, outliers;
    };
    const std::vector<Variant> variants = {{"exact", 0, 0}, {"noisy (0.2% depth noise, 10% outliers; exact normals)", 0.002, 0.1}};
    const std::string t = std::to_string(threads);
    for (size_t v = 0; v < variants.size(); ++v) {
      const std::string ws = work + "/ws" + std::to_string(sc) + "_" + std::to_string(v);
      MapPerturbation perturbation;
      perturbation.relative_noise = variants[v].noise;
      perturbation.outlier_fraction = variants[v].outliers;
      perturbation.seed = 7 + v;
      MakeWorkspaceFromSynth(synth_dir, ws, perturbation);
      struct Method {
        std::string name;
        std::vector<std::string> argv;
      };
      const std::vector<Method> methods = {
          {"colmap stereo_fusion (defaults)",
           {colmap_binary, "stereo_fusion", "--workspace_path", ws, "--output_path", ws + "/colmap.ply",
            "--StereoFusion.num_threads", t}},
          {"mvs2 stereo_fusion (defaults)",
           {mvs2_binary, "stereo_fusion", "--workspace_path", ws, "--output_path", ws + "/mvs2.ply",
            "--StereoFusion.num_threads", t}},
          {"mvs2 stereo_fusion (min_num_pixels 3 always: adaptive_min_num_pixels 0)",
           {mvs2_binary, "stereo_fusion", "--workspace_path", ws, "--output_path", ws + "/mvs2_fixed.ply",
            "--StereoFusion.num_threads", t, "--StereoFusion.adaptive_min_num_pixels", "0"}},
          {"mvs2 stereo_fusion (min_num_pixels 2)",
           {mvs2_binary, "stereo_fusion", "--workspace_path", ws, "--output_path", ws + "/mvs2_min2.ply",
            "--StereoFusion.num_threads", t, "--StereoFusion.min_num_pixels", "2"}},
          {"mvs2 stereo_fusion (min_num_pixels 5, as colmap)",
           {mvs2_binary, "stereo_fusion", "--workspace_path", ws, "--output_path", ws + "/mvs2_min5.ply",
            "--StereoFusion.num_threads", t, "--StereoFusion.min_num_pixels", "5"}},
      };
      for (const Method& method : methods) {
        Row row;
        row.scene = specs[sc].Label();
        row.variant = variants[v].name;
        row.method = method.name;
        const std::string ply = method.argv[5];
        row.run = RunFastest(method.argv, ply + ".log", repeat);
        const std::vector<Eigen::Vector3f> pred = eval::ReadPointCloud(ply);
        row.points = pred.size();
        row.eval = eval::EvaluateCloud(gt, pred, eval_options);
        std::cout << row.variant << " | " << row.method << ": " << Fixed(row.run.seconds, 2) << " s, "
                  << row.points << " points" << std::endl;
        rows.push_back(row);
      }
  }
  diagonals.push_back(specs[sc].Label() + ": " + Fixed(rows.back().eval.diagonal, 3));
  }

  // Start-up alone: what each program costs before it reads anything.
  const Measured mvs2_startup = RunFastest({mvs2_binary, "--help"}, work + "/mvs2_help.log", std::max(repeat, 3));
  const Measured colmap_startup = RunFastest({colmap_binary, "help"}, work + "/colmap_help.log", std::max(repeat, 3));

  // The table: times and ratios against colmap within each variant, cloud metrics at the default taus.
  std::ostringstream table;
  const auto& taus = rows.front().eval.scores;
  // "Without start-up" subtracts each program's own start-up (below the table) from its wall time.
  table << "| scene | maps | method | wall s | speed-up vs colmap | speed-up without start-up | CPU s | peak MB | points |"
        << " acc. mean | compl. mean |";
  for (const eval::TauScore& s : taus) table << " F (P / R) @" << Fixed(100 * s.fraction, 1) << "% |";
  table << "\n|---|---|---|---|---|---|---|---|---|---|---|";
  for (size_t i = 0; i < taus.size(); ++i) table << "---|";
  table << "\n";
  for (const Row& row : rows) {
    const Row& base = *std::find_if(rows.begin(), rows.end(),
                                    [&](const Row& r) { return r.scene == row.scene && r.variant == row.variant; });
    table << "| " << row.scene << " | " << row.variant << " | " << row.method << " | " << Fixed(row.run.seconds, 2) << " | "
          << Fixed(base.run.seconds / row.run.seconds, 2) << "x | "
          << Fixed((base.run.seconds - colmap_startup.seconds) /
                       std::max(0.01, row.run.seconds - (&row == &base ? colmap_startup : mvs2_startup).seconds),
                   2)
          << "x | " << Fixed(row.run.cpu_seconds, 2) << " | " << Fixed(row.run.peak_mb, 0) << " | " << row.points
          << " | "
          << Fixed(row.eval.accuracy_mean, 4) << " | " << Fixed(row.eval.completeness_mean, 4) << " |";
    for (const eval::TauScore& s : row.eval.scores) {
      table << " " << Fixed(s.fscore, 3) << " (" << Fixed(s.precision, 3) << " / " << Fixed(s.recall, 3) << ") |";
    }
    table << "\n";
  }
  char date[32];
  const std::time_t now = std::time(nullptr);
  std::strftime(date, sizeof(date), "%Y-%m-%d", std::gmtime(&now));
  std::ostringstream section;
  section << "## Fusion: mvs2 stereo_fusion against colmap stereo_fusion\n\n"
          << "Scenes `mvs2 synth --scene KIND --path PATH --views N` (640x480): a dense ring, where every surface is "
          << "seen by many views, and a sparse ring, where much of it is seen by two or three. The same depth and "
          << "normal maps for both programs, " << threads << " threads each. Cloud metrics against `gt/points.ply` "
          << "cropped to each scene's evaluation box (diagonals " << JoinStrings(diagonals, ", ") << " scene "
          << "units; taus are fractions of it), F-score with precision / recall. Machine: " << threads
          << "-thread run on the development VM (2 cores); date " << date << "; command `build/bench/fusion_bench "
          << "--threads " << threads << " --repeat " << repeat << " --docs docs/BENCHMARKS.md`"
          << (repeat > 1 ? " (wall time: the fastest of the runs)" : "") << ".\n\n"
          << table.str() << "\nStart-up alone, measured in the same run (fastest of " << std::max(repeat, 3)
          << "): `mvs2 --help` " << Fixed(mvs2_startup.seconds, 2) << " s, " << Fixed(mvs2_startup.peak_mb, 0)
          << " MB; `colmap help` " << Fixed(colmap_startup.seconds, 2) << " s, " << Fixed(colmap_startup.peak_mb, 0)
          << " MB.\n\n";
  std::cout << "\n" << section.str();
  if (!docs.empty()) {
    bench::ReplaceSection(docs, "## Fusion: mvs2 stereo_fusion against colmap stereo_fusion", section.str());
    std::cout << "wrote " << docs << std::endl;
  }
  return 0;
}

}  // namespace
}  // namespace mvs2

int main(int argc, char** argv) {
  try {
    return mvs2::Main(argc, argv);
  } catch (const std::exception& e) {
    std::cerr << "error: " << e.what() << std::endl;
    return 1;
  }
}
