// Depth benchmark (issue 7): the network with trained weights against the same architecture untrained and
// against the plane-sweep baseline (network/plane_sweep.h), on rendered scenes with exact depth (`mvs2 synth`
// folders), plus the self-supervised adaptation curve (network/adaptation.h) of the trained weights. Every
// method sees the same views: each view of a scene is the reference once with its first --sources neighbours
// of our view selection, the same D planes between the same depth range. Depths are scored against gt/depth
// with the metrics of `mvs2 eval depth`, pooled over every pixel of every view. Prints markdown tables and,
// with --docs, writes them into that file's "Depth" section (the other sections are kept).
//
//   build/bench/depth_bench --scene DIR [--scene DIR ...] [--weights models/mvs2_default.pt]
//       [--num_depths 0] [--sources 4] [--threads 2] [--untrained_seed 7] [--adapt_iters 0,20,50]
//       [--adapt_scenes 2] [--work DIR] [--docs docs/BENCHMARKS.md] [--command "how it was run"]
//       [--weights_label "what the docs call the weights"]
//   build/bench/depth_bench --scene DIR [...] --ablation "LABEL=CHECKPOINT" [--ablation ...] [--num_depths D]
//       [--sources V] [--ablation_note "how the variants were trained"] [--docs ...] [--command ...]
//
// With --ablation, only the listed checkpoints run (no untrained model, plane sweep or adaptation), and the
// tables (the metrics of the paper's Tables 2 and 3) go into the "Ablations" section instead
// (bench/run_ablation_bench.sh trains the variants).
//
// The scene folders must not be training scenes of the weights (scripts/run_depth_bench.sh renders new ones).

#include <sys/stat.h>

#include <algorithm>
#include <chrono>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <sstream>

#include <boost/program_options.hpp>

#include "colmap_plugin/dense_io.h"
#include "colmap_plugin/depth_range.h"
#include "colmap_plugin/sparse_model.h"
#include "colmap_plugin/view_selection.h"
#include "core/error.h"
#include "bench/bench_docs.h"
#include "core/file_io.h"
#include "core/startup.h"
#include "network/adaptation.h"
#include "network/default_weights.h"
#include "network/plane_sweep.h"
#include "network/scene_inference.h"
#include "network/training.h"
#include "pipelines/eval/depth.h"

namespace fs = std::filesystem;
namespace po = boost::program_options;

namespace mvs2 {
namespace {

using Clock = std::chrono::steady_clock;

double SecondsSince(Clock::time_point start) { return std::chrono::duration<double>(Clock::now() - start).count(); }

std::string Fixed(double v, int digits) {
  std::ostringstream out;
  out << std::fixed << std::setprecision(digits) << v;
  return out.str();
}

// A rendered scene as every method sees it: views with our neighbours and depth ranges, images, exact depth.
struct BenchScene {
  std::string name;
  ViewSet views;
  std::vector<RgbImage> images;
  std::vector<DepthMap> gt;
  std::vector<int> references;  // views with at least one neighbour
  int sources_sum = 0;          // sources over all references (fewer than asked where a view has fewer neighbours)
};

BenchScene LoadScene(const std::string& dir, int sources) {
  BenchScene scene;
  scene.name = fs::path(dir).filename().string();
  MVS2_CHECK(fs::is_directory(fs::path(dir) / "gt" / "depth"),
             dir << ": not a `mvs2 synth` folder (no gt/depth/)");
  const colmap::Reconstruction model = colmap::ReadSparseModel((fs::path(dir) / "sparse").string());
  // Writes DIR/stereo/patch-match.cfg when absent, as `mvs2 patch_match_stereo` would.
  const colmap::WorkspaceViewSelection selection = colmap::SelectWorkspaceViews(dir, colmap::ViewSelectionOptions());
  scene.views = colmap::MakeViewSet(model, selection.neighbors, colmap::DepthRangeOptions(), nullptr);
  for (size_t v = 0; v < scene.views.size(); ++v) {
    const View& view = scene.views[v];
    RgbImage image = colmap::ReadImage((fs::path(dir) / "images" / view.name).string());
    MVS2_CHECK(image.width() == view.camera.width() && image.height() == view.camera.height(),
               dir << "/images/" << view.name << ": image is " << image.width() << "x" << image.height()
                   << " but its camera is " << view.camera.width() << "x" << view.camera.height());
    scene.images.push_back(std::move(image));
    const std::string gt_path = (fs::path(dir) / "gt" / "depth" / (view.name + ".bin")).string();
    scene.gt.push_back(colmap::ReadDepthMap(gt_path));
    if (!view.neighbors.empty()) scene.references.push_back(static_cast<int>(v));
    scene.sources_sum += std::min<int>(static_cast<int>(view.neighbors.size()), sources);
  }
  MVS2_CHECK(!scene.references.empty(), dir << ": no view has a neighbour");
  return scene;
}

// Pooled errors of one method on one or more scenes.
struct Score {
  eval::DepthErrorAccumulator errors;
  double range_diff_sum = 0;  // sum over valid pixels of |d - g| / (depth_max - depth_min) of the view
  size_t range_pixels = 0;
  double seconds = 0;  // summed per-view time
  int num_views = 0;

  void Add(const View& view, const DepthMap& gt, const DepthMap& pred, const std::string& what, double view_seconds) {
    const eval::DepthErrorAccumulator one = eval::CompareDepthMaps(gt, pred, what);
    const eval::DepthMetrics m = one.Finish();
    range_diff_sum += m.abs_diff * static_cast<double>(m.num_valid) / (view.depth_max - view.depth_min);
    range_pixels += m.num_valid;
    errors.Merge(one);
    seconds += view_seconds;
    ++num_views;
  }
  void Merge(const Score& other) {
    errors.Merge(other.errors);
    range_diff_sum += other.range_diff_sum;
    range_pixels += other.range_pixels;
    seconds += other.seconds;
    num_views += other.num_views;
  }
  double AbsDiffOverRange() const { return range_pixels == 0 ? 0.0 : range_diff_sum / range_pixels; }
};

struct Row {
  std::string scene, method;
  Score score;
  double extra_seconds = -1;  // adaptation time (adaptation rows only)
};

Score RunNetwork(const BenchScene& scene, const std::string& checkpoint, int num_depths, int sources, int threads) {
  network::SceneInferenceOptions options;
  options.checkpoint_path = checkpoint;
  options.num_threads = threads;
  options.num_depths = num_depths;
  options.num_views = sources;
  options.verbose = false;
  network::SceneInference inference(options);
  Score score;
  inference.PredictRaw(scene.views, scene.references, [&](int v) { return scene.images[v]; },
                       [&](int v, network::RawViewDepth&& result) {
                         score.Add(scene.views[v], scene.gt[v], result.depth, scene.name + "/" + scene.views[v].name,
                                   result.seconds);
                       });
  return score;
}

Score RunPlaneSweep(const BenchScene& scene, const network::PlaneSweepOptions& options, int sources) {
  Score score;
  for (const int v : scene.references) {
    const std::vector<int>& neighbors = scene.views[v].neighbors;
    const std::vector<int> chosen(neighbors.begin(),
                                  neighbors.begin() + std::min<size_t>(neighbors.size(), sources));
    const auto start = Clock::now();
    const network::PlaneSweepDepth result =
        network::PlaneSweepReference(scene.views.views(), scene.images, v, chosen, options);
    score.Add(scene.views[v], scene.gt[v], result.depth, scene.name + "/" + scene.views[v].name, SecondsSince(start));
  }
  return score;
}

std::vector<int> ParseIntList(const std::string& text, const std::string& what) {
  std::vector<int> values;
  std::stringstream in(text);
  std::string item;
  while (std::getline(in, item, ',')) {
    if (item.empty()) continue;
    size_t used = 0;
    int value = 0;
    try {
      value = std::stoi(item, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    MVS2_CHECK(used == item.size() && value >= 0, what << ": expected non-negative integers, got '" << item << "'");
    values.push_back(value);
  }
  return values;
}

std::string MetricCells(const Score& s) {
  const eval::DepthMetrics m = s.errors.Finish();
  return Fixed(m.abs_rel, 4) + " | " + Fixed(s.AbsDiffOverRange(), 4) + " | " + Fixed(m.delta1, 3) + " | " +
         Fixed(m.completeness, 3) + " | " + Fixed(s.num_views > 0 ? s.seconds / s.num_views : 0.0, 2);
}

std::string AblationCells(const Score& s) {
  const eval::DepthMetrics m = s.errors.Finish();
  return Fixed(m.abs_rel, 4) + " | " + Fixed(s.AbsDiffOverRange(), 4) + " | " + Fixed(m.sq_rel, 4) + " | " +
         Fixed(m.rmse, 3) + " | " + Fixed(m.rmse_log, 4) + " | " + Fixed(m.delta1, 3) + " | " +
         Fixed(m.delta2, 3) + " | " + Fixed(m.delta3, 3) + " | " +
         Fixed(s.num_views > 0 ? s.seconds / s.num_views : 0.0, 2);
}

std::string UtcNow() {
  char date[32];
  const std::time_t now = std::time(nullptr);
  std::strftime(date, sizeof(date), "%Y-%m-%d %H:%M UTC", std::gmtime(&now));
  return date;
}

// The ablation table: every "LABEL=CHECKPOINT" on the same scenes, views, D and sources.
int RunAblations(const std::vector<std::string>& scene_dirs, const std::vector<std::string>& variants,
                 int num_depths, int sources, int threads, const std::string& note, const std::string& docs,
                 const std::string& command) {
  std::vector<std::pair<std::string, std::string>> checkpoints;
  for (const std::string& v : variants) {
    const size_t eq = v.find('=');
    MVS2_CHECK(eq != std::string::npos && eq > 0 && eq + 1 < v.size(),
               "depth_bench: --ablation must be LABEL=CHECKPOINT, got '" << v << "'");
    const std::string path = v.substr(eq + 1);
    MVS2_CHECK(fs::is_regular_file(path), path << ": the checkpoint of ablation '" << v.substr(0, eq)
                                                << "' does not exist");
    checkpoints.emplace_back(v.substr(0, eq), path);
  }
  const auto bench_start = Clock::now();
  std::vector<Score> totals(checkpoints.size());
  std::vector<std::vector<Score>> per_scene(checkpoints.size());
  std::vector<std::string> scene_names;
  for (const std::string& dir : scene_dirs) {
    const BenchScene scene = LoadScene(dir, sources);
    scene_names.push_back(scene.name);
    std::cout << "scene " << scene.name << ": " << scene.references.size() << " references" << std::endl;
    for (size_t c = 0; c < checkpoints.size(); ++c) {
      const Score score = RunNetwork(scene, checkpoints[c].second, num_depths, sources, threads);
      std::cout << "  " << checkpoints[c].first << ": " << AblationCells(score) << std::endl;
      totals[c].Merge(score);
      per_scene[c].push_back(score);
    }
  }
  std::ostringstream table;
  table << "| variant | checkpoint | Abs Rel | Abs Diff / depth range | Sq Rel | RMSE | RMSE log | delta<1.25 | "
        << "delta<1.25^2 | delta<1.25^3 | s / view |\n|---|---|---|---|---|---|---|---|---|---|---|\n";
  for (size_t c = 0; c < checkpoints.size(); ++c) {
    table << "| " << checkpoints[c].first << " | `" << checkpoints[c].second << "` | " << AblationCells(totals[c])
          << " |\n";
  }
  std::ostringstream by_scene;
  by_scene << "| variant |";
  for (const std::string& name : scene_names) by_scene << " " << name << " |";
  by_scene << "\n|---|";
  for (size_t s = 0; s < scene_names.size(); ++s) by_scene << "---|";
  by_scene << "\n";
  for (size_t c = 0; c < checkpoints.size(); ++c) {
    by_scene << "| " << checkpoints[c].first << " |";
    for (const Score& score : per_scene[c]) by_scene << " " << Fixed(score.errors.Finish().abs_rel, 4) << " |";
    by_scene << "\n";
  }
  const std::string heading = "## Ablations";
  std::ostringstream section;
  section << heading << "\n\n" << note << (note.empty() ? "" : "\n\n")
          << "Scored on the held-out scenes of \"Depth\" above, every variant with the same views (up to " << sources
          << " sources per reference, best neighbours first), the same depth range and D = "
          << (num_depths > 0 ? std::to_string(num_depths) : std::string("the checkpoint's"))
          << " planes; raw network depth, metrics pooled over every ground-truth pixel of every view (`mvs2 eval "
          << "depth`; Abs Diff divided by each view's depth range, RMSE in scene units). Machine: development VM (2 "
          << "cores, shared), " << threads << (threads == 1 ? " thread" : " threads") << "; date " << UtcNow()
          << "; command `" << command << "`; " << Fixed(SecondsSince(bench_start), 0) << " s in all.\n\n"
          << table.str() << "\nAbs Rel per scene:\n\n" << by_scene.str() << "\n";
  std::cout << "\n" << section.str();
  if (!docs.empty()) {
    bench::ReplaceSection(docs, heading, section.str());
    std::cout << "wrote " << docs << std::endl;
  }
  return 0;
}

int Main(int argc, char** argv) {
  InitProcess();
  std::vector<std::string> ablations;
  std::string ablation_note;
  std::vector<std::string> scene_dirs;
  std::string weights, work, docs, adapt_list = "0,20,50", command, weights_label;
  int num_depths = 0, sources = 4, threads = 2, adapt_scenes = 2, window = 7;
  uint64_t untrained_seed = 7;
  po::options_description desc("depth_bench");
  desc.add_options()("help,h", "help")("scene", po::value(&scene_dirs)->required(),
                                       "a `mvs2 synth` folder (repeat for several)")(
      "weights", po::value(&weights), "trained checkpoint (default: network/default_weights.h's)")(
      "num_depths", po::value(&num_depths)->default_value(num_depths), "planes D for every method; 0 = the checkpoint's")(
      "sources", po::value(&sources)->default_value(sources), "source views per reference (best neighbours first)")(
      "threads", po::value(&threads)->default_value(threads), "LibTorch threads of every method")(
      "untrained_seed", po::value(&untrained_seed)->default_value(untrained_seed), "seed of the untrained weights")(
      "window", po::value(&window)->default_value(window), "plane sweep ZNCC window")(
      "adapt_iters", po::value(&adapt_list)->default_value(adapt_list),
      "adaptation steps K to try, comma separated (K = 0 is the trained row); empty = no curve")(
      "adapt_scenes", po::value(&adapt_scenes)->default_value(adapt_scenes),
      "the adaptation curve on the first N scenes (-1 = all)")(
      "work", po::value(&work), "scratch folder for the untrained and adapted checkpoints, kept (default: a fresh "
      "temporary one, removed at the end)")(
      "docs", po::value(&docs), "markdown file whose Depth section is replaced by the tables")(
      "command", po::value(&command), "the command line to record in the docs (default: this one)")(
      "weights_label", po::value(&weights_label), "how the docs name the weights (default: their path and date)")(
      "ablation", po::value(&ablations), "LABEL=CHECKPOINT: score only these, into the Ablations section (repeat)")(
      "ablation_note", po::value(&ablation_note), "paragraph of the Ablations section on how the variants were trained");
  po::variables_map vm;
  po::store(po::parse_command_line(argc, argv, desc), vm);
  if (vm.count("help")) {
    std::cout << desc << "\n";
    return 0;
  }
  po::notify(vm);
  MVS2_CHECK(sources >= 1, "depth_bench: --sources must be at least 1, got " << sources);
  MVS2_CHECK(num_depths >= 0, "depth_bench: --num_depths must not be negative, got " << num_depths);
  if (command.empty()) {
    for (int i = 0; i < argc; ++i) command += (i ? " " : "") + std::string(argv[i]);
  }
  if (!ablations.empty()) {
    return RunAblations(scene_dirs, ablations, num_depths, sources, threads, ablation_note, docs, command);
  }
  if (weights.empty()) weights = network::DefaultWeightsPath();
  MVS2_CHECK(fs::is_regular_file(weights), weights << ": the weights file does not exist");
  const std::vector<int> adapt_iters = ParseIntList(adapt_list, "--adapt_iters");
  // The weights as the docs name them: relative to the working folder (no machine's path in committed docs),
  // with the file's date (a checkpoint re-exported during training keeps its name).
  std::string weights_shown = PathRelativeTo(fs::absolute(weights).string(), ".");
  {
    struct stat info {};
    MVS2_CHECK(stat(weights.c_str(), &info) == 0, weights << ": cannot stat the weights file");
    const std::time_t t = info.st_mtime;
    char stamp[32];
    std::strftime(stamp, sizeof(stamp), "%Y-%m-%d %H:%M UTC", std::gmtime(&t));
    weights_shown += "` (written " + std::string(stamp) + ")";
  }
  if (!weights_label.empty()) weights_shown = weights_label + "`";
  const bench::ScratchDir scratch("depth_bench", work);
  work = scratch.path();
  const auto bench_start = Clock::now();

  // The untrained model: the trained one's architecture, fresh weights from a fixed seed.
  network::NetworkOptions network_options;
  {
    network::SceneInferenceOptions probe;
    probe.checkpoint_path = weights;
    probe.num_threads = threads;
    probe.verbose = false;
    network_options = network::SceneInference(probe).network_options();
  }
  const int D = num_depths > 0 ? num_depths : network_options.num_depths;
  const std::string untrained = work + "/untrained_seed" + std::to_string(untrained_seed) + ".pt";
  {
    network::TrainerOptions trainer_options;
    trainer_options.network = network_options;
    trainer_options.seed = untrained_seed;
    trainer_options.num_threads = threads;
    network::Trainer(trainer_options).ExportCheckpoint(untrained);
  }
  network::PlaneSweepOptions sweep;
  sweep.num_depths = D;
  sweep.inverse_depth = network_options.inverse_depth;
  sweep.window = window;
  sweep.num_threads = threads;
  sweep.Check();

  const std::vector<std::string> methods = {"network, trained (" + fs::path(weights).filename().string() + ")",
                                            "network, untrained (seed " + std::to_string(untrained_seed) + ")",
                                            "plane sweep (1 - ZNCC " + std::to_string(window) + "x" +
                                                std::to_string(window) + ", winner-take-all)"};
  std::vector<Row> rows, adapt_rows;
  std::vector<Score> totals(methods.size());
  std::vector<std::string> scene_notes;
  int total_references = 0, total_sources = 0;
  for (size_t s = 0; s < scene_dirs.size(); ++s) {
    const BenchScene scene = LoadScene(scene_dirs[s], sources);
    total_references += static_cast<int>(scene.references.size());
    total_sources += scene.sources_sum;
    std::ostringstream note;
    note << "`" << scene.name << "` " << scene.views.size() << " views " << scene.images.front().width() << "x"
         << scene.images.front().height();
    scene_notes.push_back(note.str());
    std::cout << "scene " << scene.name << ": " << scene.references.size() << " references" << std::endl;
    const Score scores[3] = {RunNetwork(scene, weights, D, sources, threads),
                             RunNetwork(scene, untrained, D, sources, threads), RunPlaneSweep(scene, sweep, sources)};
    for (size_t m = 0; m < methods.size(); ++m) {
      rows.push_back({scene.name, methods[m], scores[m]});
      totals[m].Merge(scores[m]);
      std::cout << "  " << methods[m] << ": " << MetricCells(scores[m]) << std::endl;
    }
    if (adapt_scenes >= 0 && static_cast<int>(s) >= adapt_scenes) continue;
    for (const int K : adapt_iters) {
      Row row;
      row.scene = scene.name;
      row.method = "K = " + std::to_string(K);
      if (K == 0) {
        row.score = scores[0];
        row.extra_seconds = 0;
      } else {
        network::AdaptationOptions adapt;
        adapt.iterations = K;
        adapt.num_threads = threads;
        const std::string adapted = work + "/adapted_" + scene.name + "_K" + std::to_string(K) + ".pt";
        const network::AdaptationReport report =
            network::AdaptModel(weights, scene.views.views(), scene.images, adapt, adapted);
        row.extra_seconds = report.seconds;
        row.score = RunNetwork(scene, adapted, D, sources, threads);
      }
      std::cout << "  adaptation " << row.method << ": " << MetricCells(row.score) << ", adaptation "
                << Fixed(row.extra_seconds, 1) << " s" << std::endl;
      adapt_rows.push_back(row);
    }
  }
  const double total_seconds = SecondsSince(bench_start);

  std::ostringstream table;
  table << "| scene | method | Abs Rel | Abs Diff / depth range | delta<1.25 | completeness | s / view |\n"
        << "|---|---|---|---|---|---|---|\n";
  for (size_t m = 0; m < methods.size(); ++m) {
    table << "| **all** | " << methods[m] << " | " << MetricCells(totals[m])
          << " |\n";
  }
  for (const Row& row : rows) table << "| " << row.scene << " | " << row.method << " | " << MetricCells(row.score) << " |\n";
  std::ostringstream adapt_table;
  if (!adapt_rows.empty()) {
    adapt_table << "| scene | adaptation steps | Abs Rel | Abs Diff / depth range | delta<1.25 | completeness | "
                << "s / view | adaptation s |\n|---|---|---|---|---|---|---|---|\n";
    for (const Row& row : adapt_rows) {
      adapt_table << "| " << row.scene << " | " << row.method << " | " << MetricCells(row.score) << " | "
                  << Fixed(row.extra_seconds, 1) << " |\n";
    }
  }

  const std::string date = UtcNow();
  std::string scenes_text;
  for (size_t i = 0; i < scene_notes.size(); ++i) scenes_text += (i ? ", " : "") + scene_notes[i];
  const std::string heading = "## Depth: trained network against untrained and plane sweep";
  std::ostringstream section;
  section << heading << "\n\n"
          << "Held-out scenes rendered by `mvs2 synth` with seeds the training never used (" << scenes_text
          << "). Every view is the reference once with its best neighbours of our view selection, up to " << sources
          << " (" << Fixed(static_cast<double>(total_sources) / std::max(1, total_references), 1)
          << " on average); every method gets the same views, the same depth range (from "
          << "the sparse points) and D = " << D << " planes" << (network_options.inverse_depth ? " in inverse depth" : "")
          << ". Network rows are the raw depth (no cross-view filter), so completeness is 1 wherever the ground "
          << "truth has depth; the plane sweep leaves pixels no source sees at 0, and its metrics leave them out (which "
          << "flatters it: those are the hard pixels). Metrics pooled over every "
          << "ground-truth pixel of every view (`mvs2 eval depth`); Abs Diff is divided by each view's depth "
          << "range; s / view is the time of one reference on " << threads << (threads == 1 ? " thread." : " threads.")
          << " The untrained network "
          << "is the same architecture with fresh weights (seed " << untrained_seed << "). Weights `" << weights_shown
          << ". Machine: development VM (2 cores, shared); date " << date << "; command `" << command
          << "`; " << Fixed(total_seconds, 0) << " s in all.\n\n"
          << table.str()
          << "\nNo real scene of ../shared/data has ground-truth depth or geometry (templeSparseRing and "
          << "dinoSparseRing ship exact cameras and a bounding box, Middlebury withholds their ground truth; sceaux_castle "
          << "and train/ are photos and poses; the spot mesh is rendered, not photographed, and its shape and texture "
          << "are in the training set), so every scene here is synthetic.\n";
  if (!adapt_rows.empty()) {
    network::AdaptationOptions defaults;
    section << "\nSelf-supervised adaptation (`network::AdaptModel`, what `--adapt_iters K` runs) of the trained "
            << "weights on each scene's own views, no ground truth: K RMSprop steps on " << defaults.crop_width
            << "x" << defaults.crop_height << " crops at learning rate " << defaults.learning_rate
            << ", each K from the trained weights afresh, then the same inference as above.\n\n"
            << adapt_table.str();
  }
  section << "\n";
  std::cout << "\n" << section.str();
  if (!docs.empty()) {
    bench::ReplaceSection(docs, heading, section.str());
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
