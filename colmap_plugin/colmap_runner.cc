#include "colmap_plugin/colmap_runner.h"

#include <fcntl.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <sqlite3.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <deque>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iomanip>
#include <map>
#include <sstream>

#include "colmap_plugin/dense_io.h"
#include "colmap_plugin/sparse_model.h"
#include "core/camera.h"
#include "core/error.h"
#include "core/file_io.h"
#include "core/hash.h"
#include "core/strings.h"

extern char** environ;

namespace fs = std::filesystem;

namespace mvs2 {
namespace colmap {

namespace {

constexpr const char* kInstallAdvice =
    "install COLMAP (Debian/Ubuntu: sudo apt-get install colmap; scripts/install_deps.sh does it; other systems: "
    "https://colmap.github.io/install.html) or pass the path of the binary (SfmOptions::colmap_binary, "
    "--colmap_path)";

// Runs `sql` on the database read-only and calls `row` for every result row; throws naming the database and
// `what` when it cannot be opened or read.
void QueryDatabase(const std::string& database_path, const std::string& sql, const std::string& what,
                   const std::function<void(sqlite3_stmt*)>& row) {
  sqlite3* db = nullptr;
  if (sqlite3_open_v2(database_path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr) != SQLITE_OK) {
    const std::string message = db != nullptr ? sqlite3_errmsg(db) : "out of memory";
    sqlite3_close(db);
    MVS2_THROW(database_path << ": cannot open the COLMAP database (" << message << ")");
  }
  sqlite3_stmt* statement = nullptr;
  std::string error;
  if (sqlite3_prepare_v2(db, sql.c_str(), -1, &statement, nullptr) != SQLITE_OK) {
    error = sqlite3_errmsg(db);
  } else {
    int rc;
    while ((rc = sqlite3_step(statement)) == SQLITE_ROW) row(statement);
    if (rc != SQLITE_DONE) error = sqlite3_errmsg(db);
  }
  sqlite3_finalize(statement);
  sqlite3_close(db);
  MVS2_CHECK(error.empty(), database_path << ": cannot read " << what << " of the COLMAP database (" << error << ")");
}

size_t QueryCount(const std::string& database_path, const std::string& sql, const std::string& what) {
  size_t count = 0;
  QueryDatabase(database_path, sql, what, [&](sqlite3_stmt* s) {
    count = static_cast<size_t>(std::max<sqlite3_int64>(0, sqlite3_column_int64(s, 0)));
  });
  return count;
}

bool IsExecutableFile(const std::string& path) {
  std::error_code ec;
  return fs::is_regular_file(path, ec) && ::access(path.c_str(), X_OK) == 0;
}

// One colmap subcommand of a driver's sequence.
struct Step {
  std::string name;
  std::vector<std::string> args;
};

// The matcher's colmap step for `choice` (the vocab tree's path already known).
Step MatcherStep(const SfmOptions& options, const std::string& matcher, const std::string& database,
                 const std::string& vocab_tree) {
  const std::string threads = std::to_string(options.num_threads);
  std::vector<std::string> common = {"--database_path", database, "--SiftMatching.use_gpu", "0",
                                     "--SiftMatching.num_threads", threads};
  if (matcher == "exhaustive") return {"exhaustive_matcher", common};
  if (matcher == "sequential") {
    common.insert(common.end(), {"--SequentialMatching.overlap", std::to_string(options.sequential_overlap)});
    if (!vocab_tree.empty()) {
      // Loop detection: every 10th image also with its most similar images by the tree (COLMAP's defaults).
      common.insert(common.end(), {"--SequentialMatching.loop_detection", "1", "--SequentialMatching.vocab_tree_path",
                                   vocab_tree});
    }
    return {"sequential_matcher", common};
  }
  if (matcher == "vocab_tree") {
    common.insert(common.end(), {"--VocabTreeMatching.vocab_tree_path", vocab_tree, "--VocabTreeMatching.num_images",
                                 std::to_string(options.vocab_tree_num_images)});
    return {"vocab_tree_matcher", common};
  }
  MVS2_CHECK(matcher == "spatial", "unknown matcher '" << matcher << "'");
  common.insert(common.end(), {"--SpatialMatching.is_gps", "1", "--SpatialMatching.ignore_z", "1",
                               "--SpatialMatching.max_num_neighbors", std::to_string(options.spatial_max_num_neighbors),
                               "--SpatialMatching.max_distance", FormatExact(options.spatial_max_distance)});
  return {"spatial_matcher", common};
}

// The tree is built from at most this many of the scene's descriptors (a random subset of whole images,
// vocab_tree_builder --max_num_images): its k-means costs about descriptors x branching x iterations per level
// on one core. On the development machine, loaded by other builds, 60,000 descriptors took 32 s and 810,000 had
// not finished after 14 minutes; words learnt from a few hundred thousand descriptors of a scene describe the
// rest of it as well.
constexpr size_t kTreeMaxDescriptors = 250000;

// Visual words of a tree built from `num_descriptors` descriptors: one word per 25 of them, a power of two
// between 1,024 and COLMAP's default 65,536. Fewer descriptors per word leave words that no two images share;
// many more merge distinct features into one word, and retrieval sees fewer of the shared features.
int TreeVisualWords(size_t num_descriptors) {
  int words = 1024;
  while (words < 65536 && static_cast<size_t>(words) * 2 * 25 <= num_descriptors) words *= 2;
  return words;
}

// The photos' content fingerprint (names and bytes).
std::string FingerprintImages(const std::string& image_path, const std::vector<std::string>& names) {
  uint64_t hash = Fnv1a64("mvs2-photos-v1");
  for (const std::string& name : names) {
    hash = Fnv1a64(name + '\n', hash);
    hash = Fnv1a64(ReadFile((fs::path(image_path) / name).string()), hash);
  }
  return HexDigest(hash);
}

// LOG_DIR/NN_step.log, NN counting the steps from 1.
std::string StepLogPath(const std::string& log_dir, size_t index, const std::string& step) {
  std::ostringstream name;
  name << std::setw(2) << std::setfill('0') << index + 1 << "_" << step << ".log";
  return (fs::path(log_dir) / name.str()).string();
}

}  // namespace

std::string FindColmapBinary(const std::string& program) {
  MVS2_CHECK(!program.empty(), "the colmap binary name is empty; " << kInstallAdvice);
  if (program.find('/') != std::string::npos) {
    MVS2_CHECK(IsExecutableFile(program), "colmap binary '" << program << "' does not exist or is not executable; "
                                                            << kInstallAdvice);
    return program;
  }
  const char* path_env = std::getenv("PATH");
  std::istringstream dirs(path_env != nullptr ? path_env : "");
  std::string dir;
  while (std::getline(dirs, dir, ':')) {
    if (dir.empty()) dir = ".";
    const std::string candidate = (fs::path(dir) / program).string();
    if (IsExecutableFile(candidate)) return candidate;
  }
  MVS2_THROW("'" << program << "' was not found on PATH (" << (path_env != nullptr ? path_env : "unset")
                 << "); " << kInstallAdvice);
}

ColmapRunResult RunLogged(const std::string& binary, const std::vector<std::string>& args, const std::string& log_path,
                          const std::string& working_dir) {
  CreateDirectories(fs::path(log_path).parent_path().string());
  {
    std::ofstream log(log_path, std::ios::app);
    MVS2_CHECK(log.is_open(), log_path << ": cannot open the log for writing: " << std::strerror(errno));
    log << "$ " << binary;
    for (const std::string& arg : args) log << " " << arg;
    log << "\n";
  }
  std::vector<std::string> env_strings;
  bool has_qt_platform = false;
  for (char** e = environ; e != nullptr && *e != nullptr; ++e) {
    env_strings.emplace_back(*e);
    if (env_strings.back().rfind("QT_QPA_PLATFORM=", 0) == 0) has_qt_platform = true;
  }
  // colmap links Qt even for its command-line steps; without a display Qt aborts unless told to draw nowhere.
  if (!has_qt_platform) env_strings.emplace_back("QT_QPA_PLATFORM=offscreen");
  std::vector<char*> envp;
  for (std::string& s : env_strings) envp.push_back(s.data());
  envp.push_back(nullptr);
  std::vector<std::string> argv_strings = {binary};
  argv_strings.insert(argv_strings.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (std::string& s : argv_strings) argv.push_back(s.data());
  argv.push_back(nullptr);

  // fork rather than posix_spawn: the child asks to be killed when the pipeline dies (PR_SET_PDEATHSIG), so a
  // `kill -9` of the pipeline never leaves a colmap step writing into the workspace after its lock is gone,
  // where a rerun would write the same files. Between fork and exec only async-signal-safe calls; an exec
  // failure comes back through a close-on-exec pipe.
  // A relative binary would not be found from another working folder.
  const std::string executable = working_dir.empty() ? binary : fs::absolute(binary).string();
  const pid_t parent = ::getpid();
  int error_pipe[2];
  MVS2_CHECK(::pipe2(error_pipe, O_CLOEXEC) == 0, "cannot start '" << binary << "': " << std::strerror(errno));
  const auto start = std::chrono::steady_clock::now();
  const pid_t pid = ::fork();
  if (pid == 0) {
    ::close(error_pipe[0]);
    int child_error = 0;
    if (::prctl(PR_SET_PDEATHSIG, SIGKILL) != 0 || ::getppid() != parent) child_error = ESRCH;
    const int log_fd = child_error ? -1 : ::open(log_path.c_str(), O_WRONLY | O_APPEND | O_CREAT, 0644);
    const int null_fd = log_fd < 0 ? -1 : ::open("/dev/null", O_RDONLY);
    if (!child_error && (log_fd < 0 || null_fd < 0 || ::dup2(log_fd, STDOUT_FILENO) < 0 ||
                         ::dup2(log_fd, STDERR_FILENO) < 0 || ::dup2(null_fd, STDIN_FILENO) < 0)) {
      child_error = errno;
    }
    if (!child_error && !working_dir.empty() && ::chdir(working_dir.c_str()) != 0) child_error = errno;
    if (!child_error) {
      ::execve(executable.c_str(), argv.data(), envp.data());
      child_error = errno;
    }
    [[maybe_unused]] const ssize_t n = ::write(error_pipe[1], &child_error, sizeof(child_error));
    ::_exit(127);
  }
  const int fork_error = errno;
  ::close(error_pipe[1]);
  if (pid < 0) {
    ::close(error_pipe[0]);
    MVS2_THROW("cannot start '" << binary << "': " << std::strerror(fork_error));
  }
  int spawn_error = 0;
  ssize_t got = 0;
  do {
    got = ::read(error_pipe[0], &spawn_error, sizeof(spawn_error));
  } while (got < 0 && errno == EINTR);
  ::close(error_pipe[0]);
  if (got == static_cast<ssize_t>(sizeof(spawn_error))) {
    int ignored = 0;
    while (::waitpid(pid, &ignored, 0) < 0 && errno == EINTR) {
    }
    MVS2_THROW("cannot start '" << binary << "': " << std::strerror(spawn_error));
  }
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0) {
    MVS2_CHECK(errno == EINTR, "waiting for '" << binary << "' failed: " << std::strerror(errno));
  }
  ColmapRunResult result;
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  result.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  return result;
}

std::string TailOfFile(const std::string& path, int num_lines) {
  std::ifstream in(path);
  std::deque<std::string> lines;
  std::string line;
  while (std::getline(in, line)) {
    lines.push_back(line);
    if (static_cast<int>(lines.size()) > num_lines) lines.pop_front();
  }
  std::string tail;
  for (const std::string& l : lines) tail += l + "\n";
  return tail;
}

ColmapRunResult RunColmapStep(const std::string& binary, const std::string& step, const std::vector<std::string>& args,
                              const std::string& log_path, const std::string& working_dir) {
  std::vector<std::string> full_args = {step};
  full_args.insert(full_args.end(), args.begin(), args.end());
  const ColmapRunResult result = RunLogged(binary, full_args, log_path, working_dir);
  MVS2_CHECK(result.exit_code == 0, "colmap " << step << " failed with exit code " << result.exit_code
                                              << " (log: " << log_path << "); last lines of the log:\n"
                                              << TailOfFile(log_path, 15));
  return result;
}

void SfmOptions::Check() const {
  MVS2_CHECK(!colmap_binary.empty(), "SfmOptions: colmap_binary is empty");
  bool known_model = false;
  for (const CameraModelInfo& info : CameraModels()) known_model = known_model || camera_model == info.name;
  MVS2_CHECK(known_model, "SfmOptions: camera_model '" << camera_model << "' is not a COLMAP camera model");
  MVS2_CHECK(matcher == "auto" || matcher == "exhaustive" || matcher == "sequential" || matcher == "vocab_tree" ||
                 matcher == "spatial",
             "SfmOptions: matcher must be auto, exhaustive, sequential, vocab_tree or spatial, got '" << matcher
                                                                                                      << "'");
  MVS2_CHECK(vocab_tree_num_images >= 1, "SfmOptions: vocab_tree_num_images must be at least 1, got "
                                             << vocab_tree_num_images);
  MVS2_CHECK(vocab_tree_path.empty() || fs::is_regular_file(vocab_tree_path),
             vocab_tree_path << ": the vocabulary tree file does not exist (SfmOptions::vocab_tree_path, "
                                "--vocab_tree_path)");
  MVS2_CHECK(spatial_max_num_neighbors >= 1, "SfmOptions: spatial_max_num_neighbors must be at least 1, got "
                                                 << spatial_max_num_neighbors);
  MVS2_CHECK(spatial_max_distance > 0, "SfmOptions: spatial_max_distance must be positive, got "
                                           << spatial_max_distance);
  MVS2_CHECK(exhaustive_max_images >= 2, "SfmOptions: exhaustive_max_images must be at least 2, got "
                                             << exhaustive_max_images);
  MVS2_CHECK(sequential_overlap >= 1, "SfmOptions: sequential_overlap must be at least 1, got " << sequential_overlap);
  MVS2_CHECK(max_num_features >= 100, "SfmOptions: max_num_features must be at least 100, got " << max_num_features);
  MVS2_CHECK(abs_pose_min_num_inliers >= 4, "SfmOptions: abs_pose_min_num_inliers must be at least 4, got "
                                                << abs_pose_min_num_inliers);
  MVS2_CHECK(abs_pose_min_inlier_ratio > 0 && abs_pose_min_inlier_ratio <= 1,
             "SfmOptions: abs_pose_min_inlier_ratio must be in (0, 1], got " << abs_pose_min_inlier_ratio);
  MVS2_CHECK(init_min_num_inliers >= 8, "SfmOptions: init_min_num_inliers must be at least 8, got "
                                            << init_min_num_inliers);
  MVS2_CHECK(max_image_size == -1 || max_image_size >= 16,
             "SfmOptions: max_image_size must be -1 (keep) or at least 16, got " << max_image_size);
  MVS2_CHECK(num_threads == -1 || num_threads >= 1, "SfmOptions: num_threads must be -1 or positive, got "
                                                        << num_threads);
  static const char* const kSteps[] = {"feature_extractor", "exhaustive_matcher", "sequential_matcher",
                                       "vocab_tree_builder", "vocab_tree_matcher", "spatial_matcher", "mapper",
                                       "image_undistorter"};
  for (const auto& entry : extra_args) {
    MVS2_CHECK(std::find(std::begin(kSteps), std::end(kSteps), entry.first) != std::end(kSteps),
               "SfmOptions: extra_args names unknown step '" << entry.first << "'");
  }
}

MatcherChoice ChooseMatcher(const SfmOptions& options, size_t num_images, size_t num_with_gps, double gps_spread_m) {
  std::ostringstream why;
  why << std::fixed << std::setprecision(0);
  if (options.matcher == "spatial") {
    MVS2_CHECK(num_with_gps > 0, "--matcher spatial: none of the " << num_images
                                                                   << " images has a GPS position in its EXIF; use "
                                                                      "--matcher vocab_tree or exhaustive");
    why << "asked for; " << num_with_gps << " of " << num_images << " images have GPS";
    if (num_with_gps < num_images) why << " (the others get no pairs)";
    return {"spatial", why.str()};
  }
  if (options.matcher != "auto") return {options.matcher, "asked for"};
  if (static_cast<int>(num_images) <= options.exhaustive_max_images) {
    why << "auto: " << num_images << " images, at most " << options.exhaustive_max_images << " match every pair";
    return {"exhaustive", why.str()};
  }
  why << "auto: " << num_images << " images, more than " << options.exhaustive_max_images;
  if (num_with_gps == num_images && gps_spread_m >= kAutoSpatialMinSpreadMetres) {
    why << ", every one with GPS, spread over " << gps_spread_m << " m";
    return {"spatial", why.str()};
  }
  if (num_with_gps == num_images) {
    why << ", GPS spread over only " << gps_spread_m << " m (less than " << kAutoSpatialMinSpreadMetres << ")";
  } else if (num_with_gps > 0) {
    why << ", " << num_images - num_with_gps << " without GPS";
  }
  return {"vocab_tree", why.str()};
}

namespace {

// The largest horizontal distance of any image's GPS position from their mean position, times two (the
// diameter of the set, within a factor of two of the largest pairwise distance, in O(n)).
double GpsSpread(const std::vector<DatabaseImage>& images) {
  GpsPosition mean;
  size_t n = 0;
  for (const DatabaseImage& image : images) {
    if (!image.has_gps) continue;
    mean.latitude_deg += image.gps.latitude_deg;
    mean.longitude_deg += image.gps.longitude_deg;
    ++n;
  }
  if (n == 0) return 0.0;
  mean.latitude_deg /= n;
  mean.longitude_deg /= n;
  double radius = 0.0;
  for (const DatabaseImage& image : images) {
    if (image.has_gps) radius = std::max(radius, GpsHorizontalDistance(mean, image.gps));
  }
  return 2.0 * radius;
}

// Whether the names, in their (sorted) order, are one numbered sequence: the same text around one run of digits
// (the last of each name), the numbers increasing ("frame_0001.png", "frame_0002.png", ...).
bool IsNumberedSequence(const std::vector<std::string>& names) {
  std::string prefix, suffix;
  long long previous = -1;
  for (size_t i = 0; i < names.size(); ++i) {
    const std::string& name = names[i];
    const size_t end = name.find_last_of("0123456789");
    if (end == std::string::npos) return false;
    size_t begin = end;
    while (begin > 0 && std::isdigit(static_cast<unsigned char>(name[begin - 1]))) --begin;
    if (end + 1 - begin > 15) return false;
    const std::string before = name.substr(0, begin), after = name.substr(end + 1);
    const long long number = std::stoll(name.substr(begin, end + 1 - begin));
    if (i == 0) {
      prefix = before;
      suffix = after;
    } else if (before != prefix || after != suffix || number <= previous) {
      return false;
    }
    previous = number;
  }
  return names.size() >= 2;
}

// The probe of a numbered sequence: pairs matched and verified with at least kProbeMinInliers inliers among
// kProbePairs consecutive pairs and kProbePairs far-apart pairs (half the sequence apart).
constexpr size_t kProbePairs = 20;
constexpr int kProbeMinInliers = 30;
struct SequenceProbe {
  size_t consecutive = 0, consecutive_good = 0, far = 0, far_good = 0;
  // Video frames, or photos taken along a path: neighbours in the sequence overlap, distant ones do not.
  bool sequential() const { return consecutive_good * 10 >= consecutive * 8 && far_good * 10 <= far * 3; }
};

// Matches the probe's pairs into `database` (colmap matches_importer with a pair list written to `work_dir`; the
// pairs stay there, and the matcher that runs next skips them) and counts those that match well.
SequenceProbe ProbeSequence(const SfmOptions& options, const std::string& database,
                            const std::vector<std::string>& names, const std::string& work_dir,
                            const std::function<void(Step&)>& run) {
  const size_t n = names.size();
  std::vector<std::pair<size_t, size_t>> consecutive, far;
  const size_t num_consecutive = std::min(kProbePairs, n - 1), num_far = std::min(kProbePairs, n / 2);
  for (size_t k = 0; k < num_consecutive; ++k) {
    const size_t i = k * (n - 1) / num_consecutive;
    consecutive.push_back({i, i + 1});
  }
  for (size_t k = 0; k < num_far; ++k) {
    const size_t i = k * (n / 2) / num_far;
    far.push_back({i, i + n / 2});
  }
  std::ostringstream list;
  for (const auto& pairs : {consecutive, far}) {
    for (const auto& [a, b] : pairs) list << names[a] << " " << names[b] << "\n";
  }
  const std::string list_path = (fs::path(work_dir) / "sequence_probe_pairs.txt").string();
  WriteTextFileAtomic(list_path, list.str());
  Step step{"matches_importer",
            {"--database_path", database, "--match_list_path", list_path, "--match_type", "pairs",
             "--SiftMatching.use_gpu", "0", "--SiftMatching.num_threads", std::to_string(options.num_threads)}};
  run(step);
  std::map<std::string, uint64_t> ids;
  for (const DatabaseImage& image : ReadDatabaseImages(database)) ids[image.name] = image.image_id;
  std::map<uint64_t, int> inliers;
  QueryDatabase(database, "SELECT pair_id, rows FROM two_view_geometries", "the two-view geometries",
                [&](sqlite3_stmt* statement) {
                  inliers[static_cast<uint64_t>(sqlite3_column_int64(statement, 0))] =
                      sqlite3_column_int(statement, 1);
                });
  const auto good = [&](const std::pair<size_t, size_t>& pair) {
    const uint64_t a = ids[names[pair.first]], b = ids[names[pair.second]];
    const uint64_t pair_id = std::min(a, b) * 2147483647ull + std::max(a, b);  // colmap's pair id
    const auto it = inliers.find(pair_id);
    return it != inliers.end() && it->second >= kProbeMinInliers;
  };
  SequenceProbe probe;
  probe.consecutive = consecutive.size();
  probe.far = far.size();
  for (const auto& pair : consecutive) probe.consecutive_good += good(pair) ? 1 : 0;
  for (const auto& pair : far) probe.far_good += good(pair) ? 1 : 0;
  return probe;
}

struct Matching {
  MatcherChoice choice;
  std::string vocab_tree;
  std::string origin;  // built, reused or given
  size_t with_gps = 0;
};

// Chooses the matcher for the extracted features in `database` and runs it through `run` (which numbers, logs
// and times each colmap step); for vocab_tree without a given tree, first builds one from the database into
// `cache_dir` (atomically, reused while KEY is the same) unless it is there.
Matching RunMatching(const SfmOptions& options, const std::string& database, const std::string& image_path,
                     const std::vector<std::string>& names, const std::string& cache_dir,
                     const std::function<void(Step&)>& run) {
  Matching matching;
  // The GPS positions matter only where they decide.
  double spread = 0.0;
  if (options.matcher == "spatial" ||
      (options.matcher == "auto" && static_cast<int>(names.size()) > options.exhaustive_max_images)) {
    const std::vector<DatabaseImage> images = ReadDatabaseImages(database);
    for (const DatabaseImage& image : images) matching.with_gps += image.has_gps ? 1 : 0;
    spread = GpsSpread(images);
  }
  matching.choice = ChooseMatcher(options, names.size(), matching.with_gps, spread);
  // auto between exhaustive's limit and a tree: names in one numbered sequence may be video frames, or a camera's
  // numbered photos of an unordered set, which names cannot tell apart; a few matched pairs can.
  bool loop_detection = false;
  if (options.matcher == "auto" && matching.choice.matcher == "vocab_tree" && IsNumberedSequence(names)) {
    const SequenceProbe probe = ProbeSequence(options, database, names, fs::path(database).parent_path().string(), run);
    std::ostringstream why;
    why << "; the names are one numbered sequence, and of " << probe.consecutive << " consecutive pairs "
        << probe.consecutive_good << " match, of " << probe.far << " pairs half the sequence apart " << probe.far_good
        << " (at least " << kProbeMinInliers << " inliers)";
    if (probe.sequential()) {
      matching.choice.matcher = "sequential";
      why << ": a sequence, with loop detection";
      loop_detection = true;
    } else {
      why << ": not a sequence";
    }
    matching.choice.reason += why.str();
  }
  if (matching.choice.matcher == "vocab_tree" || loop_detection) {
    if (!options.vocab_tree_path.empty()) {
      matching.vocab_tree = fs::absolute(options.vocab_tree_path).string();
      matching.origin = "given";
    } else {
      // Keyed by what the features come from, not the features themselves: extraction with several threads is
      // not bit-reproducible, and a tree from an earlier extraction of the same photos serves as well.
      const std::string photos =
          options.images_fingerprint.empty() ? FingerprintImages(image_path, names) : options.images_fingerprint;
      std::string key_text = "mvs2-vocab-tree-v1\n" + photos + "\n" + std::to_string(options.max_num_features);
      const auto extraction = options.extra_args.find("feature_extractor");
      if (extraction != options.extra_args.end()) key_text += "\n" + JoinStrings(extraction->second, " ");
      const std::string name = "vocab_tree_" + HexDigest(Fnv1a64(key_text)) + ".bin";
      matching.vocab_tree = (fs::path(cache_dir) / name).string();
      matching.origin = "reused";
      if (!fs::is_regular_file(matching.vocab_tree)) {
        CreateDirectories(cache_dir);
        RemoveStaleTemporaries(cache_dir);
        const size_t descriptors =
            QueryCount(database, "SELECT SUM(rows) FROM descriptors", "the descriptors table");
        const size_t per_image = std::max<size_t>(1, descriptors / std::max<size_t>(1, names.size()));
        const size_t max_images = std::max<size_t>(1, std::min(names.size(), kTreeMaxDescriptors / per_image));
        WriteFileAtomicPath(matching.vocab_tree, [&](const std::string& tmp) {
          Step build{"vocab_tree_builder",
                     {"--database_path", database, "--vocab_tree_path", tmp, "--num_visual_words",
                      std::to_string(TreeVisualWords(std::min(descriptors, max_images * per_image))),
                      "--max_num_images", std::to_string(max_images)}};
          run(build);
        });
        matching.origin = "built";
        // One tree per cache: the others were built from other photos.
        for (const fs::directory_entry& entry : fs::directory_iterator(cache_dir)) {
          const std::string other = entry.path().filename().string();
          if (other != name && other.rfind("vocab_tree_", 0) == 0) RemoveAll(entry.path().string());
        }
      }
    }
  }
  Step step = MatcherStep(options, matching.choice.matcher, database, matching.vocab_tree);
  run(step);
  return matching;
}

}  // namespace

SfmResult RunSfm(const std::string& image_path, const std::string& workspace_path, const SfmOptions& options) {
  options.Check();
  const std::string binary = FindColmapBinary(options.colmap_binary);
  SfmResult result;
  result.workspace_path = workspace_path;
  result.input_images = ListImages(image_path);
  MVS2_CHECK(result.input_images.size() >= 2,
             image_path << ": SfM needs at least 2 images, found " << result.input_images.size());
  const fs::path sfm = fs::path(workspace_path) / "sfm";
  // sfm/ holds only what this driver made: a stale database would make feature_extractor skip images, stale
  // models would be mistaken for new ones.
  std::error_code ec;
  fs::remove_all(sfm, ec);
  MVS2_CHECK(!ec, sfm.string() << ": cannot clear the previous SfM run: " << ec.message());
  const std::string database = (sfm / "database.db").string();
  const std::string sparse = (sfm / "sparse").string();
  result.log_dir = (sfm / "logs").string();
  CreateDirectories(sparse);
  CreateDirectories(result.log_dir);

  const std::string threads = std::to_string(options.num_threads);
  size_t num_steps = 0;
  std::string last_log;
  // Numbers, logs and times one colmap step.
  const auto run = [&](Step& step) {
    // colmap logs through glog, to /tmp files by default; on stderr its messages land in our log.
    step.args.insert(step.args.begin(), {"--log_to_stderr", "1"});
    const auto extra = options.extra_args.find(step.name);
    if (extra != options.extra_args.end()) step.args.insert(step.args.end(), extra->second.begin(), extra->second.end());
    last_log = StepLogPath(result.log_dir, num_steps++, step.name);
    const ColmapRunResult run = RunColmapStep(binary, step.name, step.args, last_log);
    result.timings.push_back({step.name, run.seconds});
  };
  Progress progress("SfM", 4, options.progress);
  Step extract{"feature_extractor",
               {"--database_path", database, "--image_path", image_path, "--ImageReader.camera_model",
                options.camera_model, "--ImageReader.single_camera", options.single_camera ? "1" : "0",
                "--SiftExtraction.use_gpu", "0", "--SiftExtraction.num_threads", threads,
                "--SiftExtraction.max_num_features", std::to_string(options.max_num_features)}};
  run(extract);
  progress.Step("feature_extractor");

  const std::string cache_dir = options.vocab_tree_cache_dir.empty()
                                    ? (fs::path(workspace_path) / ".mvs2" / "vocab_tree").string()
                                    : options.vocab_tree_cache_dir;
  const Matching matching = RunMatching(options, database, image_path, result.input_images, cache_dir, run);
  result.matcher = matching.choice;
  result.vocab_tree_path = matching.vocab_tree;
  result.vocab_tree_origin = matching.origin;
  result.num_images_with_gps = matching.with_gps;
  // colmap always leaves a database; only the tests' stand-ins for it do not.
  if (fs::exists(database)) {
    const DatabasePairCounts pairs = CountDatabasePairs(database);
    result.num_matched_pairs = pairs.matched;
    result.num_verified_pairs = pairs.verified;
  }
  progress.Step(result.timings.back().step);

  Step map{"mapper",
           {"--database_path", database, "--image_path", image_path, "--output_path", sparse, "--Mapper.num_threads",
            threads, "--Mapper.abs_pose_min_num_inliers", std::to_string(options.abs_pose_min_num_inliers),
            "--Mapper.abs_pose_min_inlier_ratio", FormatExact(options.abs_pose_min_inlier_ratio),
            "--Mapper.init_min_num_inliers", std::to_string(options.init_min_num_inliers),
            "--Mapper.ba_refine_principal_point", options.refine_principal_point ? "1" : "0"}};
  run(map);
  progress.Step("mapper");

  // Keep the model with the most registered images.
  for (const fs::directory_entry& entry : fs::directory_iterator(sparse)) {
    if (!entry.is_directory()) continue;
    ++result.num_models;
    const Reconstruction model = ReadSparseModel(entry.path().string());
    if (result.model_path.empty() || model.images.size() > result.registered_images.size()) {
      result.model_path = entry.path().string();
      result.registered_images.clear();
      for (const Image& image : model.images) result.registered_images.push_back(image.name);
    }
  }
  MVS2_CHECK(result.num_models > 0, "colmap mapper registered no images of " << image_path << " (log: " << last_log
                                                                             << "); last lines of the log:\n"
                                                                             << TailOfFile(last_log, 15));
  std::sort(result.registered_images.begin(), result.registered_images.end());
  std::set_difference(result.input_images.begin(), result.input_images.end(), result.registered_images.begin(),
                      result.registered_images.end(), std::back_inserter(result.dropped_images));
  Step undistort{"image_undistorter",
                 {"--image_path", image_path, "--input_path", result.model_path, "--output_path", workspace_path,
                  "--output_type", "COLMAP", "--max_image_size", std::to_string(options.max_image_size)}};
  run(undistort);
  progress.Step("image_undistorter");
  progress.Finish();
  return result;
}

std::vector<DatabaseImage> ReadDatabaseImages(const std::string& database_path) {
  std::vector<DatabaseImage> images;
  QueryDatabase(database_path,
                "SELECT image_id, name, camera_id, prior_tx, prior_ty, prior_tz FROM images ORDER BY image_id",
                "the images table", [&](sqlite3_stmt* statement) {
                  DatabaseImage image;
                  image.image_id = static_cast<uint32_t>(sqlite3_column_int64(statement, 0));
                  const unsigned char* name = sqlite3_column_text(statement, 1);
                  image.name = name != nullptr ? reinterpret_cast<const char*>(name) : "";
                  image.camera_id = static_cast<uint32_t>(sqlite3_column_int64(statement, 2));
                  image.has_gps = sqlite3_column_type(statement, 3) != SQLITE_NULL &&
                                  sqlite3_column_type(statement, 4) != SQLITE_NULL &&
                                  sqlite3_column_type(statement, 5) != SQLITE_NULL;
                  if (image.has_gps) {
                    image.gps.latitude_deg = sqlite3_column_double(statement, 3);
                    image.gps.longitude_deg = sqlite3_column_double(statement, 4);
                    image.gps.altitude_m = sqlite3_column_double(statement, 5);
                  }
                  images.push_back(image);
                });
  return images;
}

DatabasePairCounts CountDatabasePairs(const std::string& database_path) {
  DatabasePairCounts counts;
  counts.matched = QueryCount(database_path, "SELECT COUNT(*) FROM matches", "the matches table");
  counts.verified =
      QueryCount(database_path, "SELECT COUNT(*) FROM two_view_geometries WHERE rows > 0", "the two-view geometries");
  return counts;
}

std::string TriangulateKnownPoses(const std::string& image_path, const std::string& model_path,
                                  const std::string& work_dir, const SfmOptions& options) {
  options.Check();
  const std::string binary = FindColmapBinary(options.colmap_binary);
  const Reconstruction given = ReadSparseModel(model_path);
  MVS2_CHECK(given.images.size() >= 2, model_path << ": triangulation needs at least 2 images, the model has "
                                                  << given.images.size());
  std::error_code ec;
  fs::remove_all(work_dir, ec);  // a stale database would make feature_extractor skip images
  MVS2_CHECK(!ec, work_dir << ": cannot clear the previous triangulation: " << ec.message());
  const fs::path work(work_dir);
  const std::string known = (work / "known").string(), triangulated = (work / "triangulated").string();
  const std::string database = (work / "database.db").string(), list = (work / "image_list.txt").string();
  const std::string log_dir = (work / "logs").string();
  CreateDirectories(known);
  CreateDirectories(triangulated);
  CreateDirectories(log_dir);

  std::vector<const Image*> by_name;
  for (const Image& image : given.images) by_name.push_back(&image);
  std::sort(by_name.begin(), by_name.end(), [](const Image* a, const Image* b) { return a->name < b->name; });
  std::ostringstream names;
  for (const Image* image : by_name) names << image->name << "\n";
  WriteFileAtomic(list, [&](std::ostream& out) { out << names.str(); });

  const std::string threads = std::to_string(options.num_threads);
  size_t num_steps = 0;
  const auto run = [&](Step& step) {
    step.args.insert(step.args.begin(), {"--log_to_stderr", "1"});
    RunColmapStep(binary, step.name, step.args, StepLogPath(log_dir, num_steps++, step.name));
  };
  Progress progress("triangulation", 3, options.progress);
  Step extract{"feature_extractor",
               {"--database_path", database, "--image_path", image_path, "--image_list_path", list,
                "--ImageReader.camera_model", "PINHOLE", "--ImageReader.single_camera", "0",
                "--SiftExtraction.use_gpu", "0", "--SiftExtraction.num_threads", threads,
                "--SiftExtraction.max_num_features", std::to_string(options.max_num_features)}};
  run(extract);
  progress.Step("feature_extractor");
  std::vector<std::string> image_names;
  for (const Image* image : by_name) image_names.push_back(image->name);
  const std::string cache_dir = options.vocab_tree_cache_dir.empty()
                                    ? (work.parent_path() / "vocab_tree").string()
                                    : options.vocab_tree_cache_dir;
  const Matching matching = RunMatching(options, database, image_path, image_names, cache_dir, run);
  progress.Step(matching.choice.matcher + " matcher");

  // The model as the database numbers it: the extractor assigns ids in the order its threads finish, one camera
  // per image; the 2D points come from the database.
  Reconstruction renumbered;
  for (const DatabaseImage& entry : ReadDatabaseImages(database)) {
    const Image* original = nullptr;
    for (const Image* image : by_name) {
      if (image->name == entry.name) original = image;
    }
    MVS2_CHECK(original != nullptr, database << ": image '" << entry.name << "' is not in " << model_path);
    renumbered.cameras[entry.camera_id] = given.cameras.at(original->camera_id);
    Image image;
    image.image_id = entry.image_id;
    image.camera_id = entry.camera_id;
    image.name = entry.name;
    image.pose = original->pose;
    renumbered.images.push_back(image);
  }
  MVS2_CHECK(renumbered.images.size() == by_name.size(),
             database << ": feature_extractor stored " << renumbered.images.size() << " of the " << by_name.size()
                      << " images of " << model_path << " (log: " << log_dir << ")");
  WriteSparseModel(renumbered, known, ModelFormat::kText);
  Step triangulate{"point_triangulator",
                   {"--database_path", database, "--image_path", image_path, "--input_path", known, "--output_path",
                    triangulated, "--Mapper.num_threads", threads, "--Mapper.ba_refine_focal_length", "0",
                    "--Mapper.ba_refine_principal_point", "0", "--Mapper.ba_refine_extra_params", "0"}};
  run(triangulate);
  progress.Step("point_triangulator");
  progress.Finish();

  const Reconstruction result = ReadSparseModel(triangulated);
  MVS2_CHECK(!result.points3D.empty(), model_path << ": colmap point_triangulator found no 3D point for the given "
                                                  << "poses (do the images overlap, are the poses right?); logs: "
                                                  << log_dir);
  MVS2_CHECK(result.images.size() == by_name.size(),
             model_path << ": colmap point_triangulator kept " << result.images.size() << " of " << by_name.size()
                        << " images (logs: " << log_dir << ")");
  return triangulated;
}

std::string FormatSfmResult(const SfmResult& result) {
  std::ostringstream out;
  out << std::fixed << std::setprecision(1);
  out << "SfM: " << result.registered_images.size() << " of " << result.input_images.size()
      << " images registered (model " << result.model_path << ", " << result.num_models << " model(s))\n";
  if (!result.dropped_images.empty()) {
    out << "SfM: " << result.dropped_images.size() << " image(s) dropped:";
    for (const std::string& name : result.dropped_images) out << " " << name;
    out << "\n";
  }
  out << "SfM: matcher " << result.matcher.matcher << " (" << result.matcher.reason << "): "
      << result.num_matched_pairs << " pairs matched, " << result.num_verified_pairs << " verified";
  if (!result.vocab_tree_path.empty()) {
    out << "; vocabulary tree " << result.vocab_tree_path << " (" << result.vocab_tree_origin << ")";
  }
  out << "\n";
  for (const SfmStepTiming& timing : result.timings) out << "SfM: " << timing.step << " " << timing.seconds << " s\n";
  out << "SfM: dense workspace " << result.workspace_path << ", logs in " << result.log_dir << "\n";
  return out.str();
}

}  // namespace colmap
}  // namespace mvs2
