// Times the MVS2 network's forward pass per reference view on this machine's CPU (or a GPU), with the split
// between feature extraction, warping (+ cost volume), regularisation and refinement, and peak memory.
//
//   network_bench [--threads N] [--repeats R] [--views N] [--device cpu] [--large 0|1]
//       runs every configuration, each in its own process (so each peak memory is its own), and prints a
//       markdown table;
//   network_bench --width W --height H --depths D [...]: one configuration, one table row;
//   network_bench --scene 1 --width W --height H --depths D --views N [--budget_gb G]: one scene row.
#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <iostream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include <unistd.h>

#include <torch/torch.h>

#include "core/camera.h"
#include "core/error.h"
#include "core/pose.h"
#include "core/startup.h"
#include "bench/bench_docs.h"
#include "network/device.h"
#include "network/large_block_allocator.h"
#include "network/model.h"
#include "network/checkpoint.h"
#include "network/scene_inference.h"
#include "network/tensor_convert.h"

namespace {

using mvs2::network::MVS2Net;
using mvs2::network::NetworkInput;
using mvs2::network::NetworkOptions;
using mvs2::network::StageTimings;

struct BenchOptions {
  int threads = 2;       // LibTorch intra-op threads
  int repeats = 2;       // timed forward passes after one warm-up
  int views = 3;         // N views per group
  std::string device = "cpu";
  int large = 1;         // include 1600x1200
  int width = 0, height = 0, depths = 0;  // > 0: a single configuration
  // Scene mode (network/scene_inference.h): `views` views in a row, each the reference once with its nearest
  // min(views - 1, 4) sources, features cached, planes chunked to the budget.
  int scene = 0;
  double budget_gb = 4.0;  // scene mode: memory budget (<= 0: none)
};

BenchOptions Parse(int argc, char** argv, std::string* self) {
  *self = argv[0];
  BenchOptions options;
  std::map<std::string, std::string> values;
  for (int i = 1; i < argc; ++i) {
    const std::string key = argv[i];
    MVS2_CHECK(key.rfind("--", 0) == 0 && i + 1 < argc, "network_bench: expected --key value, got '" << key << "'");
    values[key.substr(2)] = argv[++i];
  }
  auto integer = [&](const char* key, int* out) {
    auto it = values.find(key);
    if (it == values.end()) return;
    char* end = nullptr;
    *out = static_cast<int>(std::strtol(it->second.c_str(), &end, 10));
    MVS2_CHECK(end != nullptr && *end == '\0', "network_bench: --" << key << " is not an integer: " << it->second);
    values.erase(it);
  };
  integer("threads", &options.threads);
  integer("repeats", &options.repeats);
  integer("views", &options.views);
  integer("large", &options.large);
  integer("width", &options.width);
  integer("height", &options.height);
  integer("depths", &options.depths);
  integer("scene", &options.scene);
  if (values.count("budget_gb")) {
    options.budget_gb = std::atof(values["budget_gb"].c_str());
    values.erase("budget_gb");
  }
  if (values.count("device")) {
    options.device = values["device"];
    values.erase("device");
  }
  MVS2_CHECK(values.empty(), "network_bench: unknown option --" << values.begin()->first);
  MVS2_CHECK(options.repeats >= 1 && options.views >= 2 && options.threads >= 1,
             "network_bench: need --repeats >= 1, --views >= 2, --threads >= 1");
  return options;
}

long MinorFaults() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return usage.ru_minflt;
}

double PeakRssMiB() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return usage.ru_maxrss / 1024.0;  // ru_maxrss is in KiB on Linux
}

// A row of cameras looking at a point 5 units ahead, random images: timing does not depend on the content.
NetworkInput MakeInput(int width, int height, int views, const c10::Device& device) {
  std::vector<torch::Tensor> K, T;
  for (int k = 0; k < views; ++k) {
    const double f = 0.9 * width;
    K.push_back(mvs2::network::IntrinsicsTensor(mvs2::Camera::Pinhole(width, height, f, f, 0.5 * width, 0.5 * height)));
    const mvs2::Pose pose = mvs2::Pose::LookAt(Eigen::Vector3d(0.3 * (k - 0.5 * (views - 1)), 0.05 * k, 0.0),
                                               Eigen::Vector3d(0, 0, 5), Eigen::Vector3d(0, -1, 0));
    T.push_back(mvs2::network::PoseTensor(pose));
  }
  NetworkInput input;
  input.images = torch::rand({views, 3, height, width}).to(device);
  input.K = torch::stack(K).to(device);
  input.world_to_cam = torch::stack(T).to(device);
  input.depth_min = torch::full({views}, 2.0f).to(device);
  input.depth_max = torch::full({views}, 10.0f).to(device);
  return input;
}

int RunOne(const BenchOptions& options) {
  mvs2::network::SetTorchThreads(options.threads);
  const c10::Device device = mvs2::network::ResolveDevice(options.device);
  NetworkOptions network;
  network.num_views = options.views;
  network.num_depths = options.depths;
  torch::manual_seed(0);
  MVS2Net net(network);
  net->to(device);
  net->eval();
  const NetworkInput input = MakeInput(options.width, options.height, options.views, device);
  torch::NoGradGuard no_grad;
  net->forward(input);  // warm-up: first-touch allocations, oneDNN primitive creation
  StageTimings timings;
  const long faults_before = MinorFaults();
  const auto start = std::chrono::steady_clock::now();
  for (int r = 0; r < options.repeats; ++r) {
    const mvs2::network::NetworkOutput out = net->forward(input, &timings);
    if (device.is_cuda()) out.depth.cpu();  // wait for the GPU
  }
  const double total = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  const double per_view = total / (options.repeats * options.views);
  const double scale = 1.0 / (options.repeats * options.views);
  // Page faults in the timed passes: fresh pages are slow in VMs (core/startup.h), so a high count explains
  // a slow row.
  const double faults_per_view = (MinorFaults() - faults_before) * scale;
  std::printf("| %dx%d | %d | %d | %d | %.3f | %.3f | %.3f | %.3f | %.3f | %.0f | %.0f |\n", options.width,
              options.height, options.depths, options.views, options.threads, per_view, timings.features_s * scale,
              timings.warping_s * scale, timings.regularization_s * scale, timings.refinement_s * scale,
              PeakRssMiB(), faults_per_view);
  return 0;
}

// One scene through SceneInference: per reference view time (the first view's warm-up excluded), the smallest
// plane chunk the budget allowed, the estimated and the measured peak memory.
int RunScene(const BenchOptions& options) {
  NetworkOptions network;
  network.num_depths = options.depths;
  torch::manual_seed(0);
  MVS2Net net(network);
  net->eval();
  const mvs2::bench::ScratchDir scratch("network_bench", "");
  const std::string checkpoint = scratch.path() + "/untrained.ckpt";
  mvs2::network::SaveCheckpoint(checkpoint, net);
  const NetworkInput input = MakeInput(options.width, options.height, options.views, c10::Device(c10::kCPU));
  mvs2::ViewSet views;
  std::vector<mvs2::RgbImage> images;
  const torch::Tensor rgb = (input.images * 255.0).to(torch::kUInt8).permute({0, 2, 3, 1}).contiguous();
  for (int k = 0; k < options.views; ++k) {
    mvs2::View view;
    view.name = "view" + std::to_string(k);
    const double f = 0.9 * options.width;
    view.camera = mvs2::Camera::Pinhole(options.width, options.height, f, f, 0.5 * options.width, 0.5 * options.height);
    view.pose = mvs2::Pose::LookAt(Eigen::Vector3d(0.3 * (k - 0.5 * (options.views - 1)), 0.05 * k, 0.0),
                                   Eigen::Vector3d(0, 0, 5), Eigen::Vector3d(0, -1, 0));
    view.depth_min = 2.0;
    view.depth_max = 10.0;
    for (int d = 1; d < options.views; ++d) {
      if (k - d >= 0) view.neighbors.push_back(k - d);
      if (k + d < options.views) view.neighbors.push_back(k + d);
    }
    views.Add(view);
    mvs2::RgbImage image(options.width, options.height);
    std::memcpy(image.data().data(), rgb[k].data_ptr<uint8_t>(), image.data().size());
    images.push_back(std::move(image));
  }
  mvs2::network::SceneInferenceOptions scene;
  scene.checkpoint_path = checkpoint;
  scene.device = options.device;
  scene.num_threads = options.threads;
  scene.num_views = std::min(options.views - 1, 4);
  scene.memory_budget_gb = options.budget_gb;
  scene.verbose = false;
  mvs2::network::SceneInference inference(scene);
  std::vector<double> seconds;
  std::vector<int> all;
  for (int k = 0; k < options.views; ++k) all.push_back(k);
  inference.PredictRaw(views, all, [&](int v) { return images[v]; },
                       [&](int, mvs2::network::RawViewDepth&& r) { seconds.push_back(r.seconds); });
  double timed = 0.0;
  for (size_t k = 1; k < seconds.size(); ++k) timed += seconds[k];
  const int S = scene.num_views;
  const int chunk = inference.stats().min_plane_chunk;
  const mvs2::network::SceneInferenceStats& stats = inference.stats();
  const double n = static_cast<double>(options.views);
  std::printf("| %dx%d | %d | %d views, %d sources | %d | %.1f | %.3f | %.3f | %.3f | %.3f | %d | %.0f | %.0f |\n",
              options.width, options.height, options.depths, options.views, S, options.threads, options.budget_gb,
              timed / std::max<size_t>(1, seconds.size() - 1), stats.features_s / n, stats.warping_s / n,
              stats.regularization_s / n, chunk,
              inference.EstimateReferenceBytes(options.width, options.height, S, chunk) / 1048576.0, PeakRssMiB());
  return 0;
}

int RunAll(const BenchOptions& options, const std::string& self) {
  const NetworkOptions defaults;
  std::printf("Default preset (network/network_options.h): F = %d matching channels, U-Net %d-%d-%d-%d, "
              "%d SPN iterations, guided upsampling %s; device %s; malloc as InitProcess() sets it, LibTorch's large blocks in a region of their own; time per reference view = forward "
              "time / N.\n\n",
              defaults.feature_channels, defaults.regularizer_channels, 2 * defaults.regularizer_channels,
              4 * defaults.regularizer_channels, 8 * defaults.regularizer_channels, defaults.spn_iterations,
              defaults.guided_upsampling ? "on" : "off", options.device.c_str());
  std::printf("| image | D | N | threads | per view (s) | features (s) | warping + cost (s) | regularisation (s) "
              "| refinement + upsampling (s) | peak RSS (MiB) | page faults per view |\n"
              "|---|---|---|---|---|---|---|---|---|---|---|\n");
  std::fflush(stdout);
  std::vector<std::vector<int>> configs = {{640, 480, 64}, {640, 480, 128}, {640, 480, 192}};
  if (options.large) configs.push_back({1600, 1200, 64});
  int status = 0;
  for (const auto& c : configs) {
    std::ostringstream command;
    command << "'" << self << "' --width " << c[0] << " --height " << c[1] << " --depths " << c[2] << " --threads "
            << options.threads << " --repeats " << options.repeats << " --views " << options.views << " --device "
            << options.device;
    const int rc = std::system(command.str().c_str());
    if (rc != 0) {
      std::printf("| %dx%d | %d | failed with status %d |\n", c[0], c[1], c[2], rc);
      status = 1;
    }
    std::fflush(stdout);
  }
  std::printf("\nScene inference (network/scene_inference.h): every view the reference once, features cached, planes "
              "chunked to the memory budget; per view = mean over the references after the first.\n\n"
              "| image | D | scene | threads | budget (GB) | per view (s) | features (s) | warping + cost (s) "
              "| regularisation (s) | planes per chunk | estimated peak (MiB) | peak RSS (MiB) |\n"
              "|---|---|---|---|---|---|---|---|---|---|---|---|\n");
  std::fflush(stdout);
  std::vector<std::vector<int>> scenes = {{640, 480, 64, 5}};
  if (options.large) scenes.push_back({1600, 1200, 64, 3});
  for (const auto& c : scenes) {
    std::ostringstream command;
    command << "'" << self << "' --scene 1 --width " << c[0] << " --height " << c[1] << " --depths " << c[2]
            << " --views " << c[3] << " --threads " << options.threads << " --budget_gb " << options.budget_gb
            << " --device " << options.device;
    const int rc = std::system(command.str().c_str());
    if (rc != 0) {
      std::printf("| %dx%d | %d | failed with status %d |\n", c[0], c[1], c[2], rc);
      status = 1;
    }
    std::fflush(stdout);
  }
  return status;
}

}  // namespace

int main(int argc, char** argv) {
  mvs2::InitProcess();
  mvs2::network::UseLargeBlockAllocator();  // as the network's executables have it
  try {
    std::string self;
    const BenchOptions options = Parse(argc, argv, &self);
    if (options.width > 0 || options.height > 0 || options.depths > 0) {
      MVS2_CHECK(options.width > 0 && options.height > 0 && options.depths >= 2,
                 "network_bench: --width, --height and --depths go together");
      return options.scene ? RunScene(options) : RunOne(options);
    }
    return RunAll(options, self);
  } catch (const std::exception& e) {
    std::cerr << "network_bench: " << e.what() << std::endl;
    return 1;
  }
}
