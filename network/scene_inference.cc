#include "network/scene_inference.h"

#include <algorithm>
#include <chrono>
#include <iostream>
#include <list>
#include <sstream>
#include <unordered_map>

#include <torch/torch.h>

#include "core/error.h"
#include "core/progress.h"
#include "network/checkpoint.h"
#include "network/geometric_filter.h"
#include "network/device.h"
#include "network/large_block_allocator.h"
#include "network/model.h"
#include "network/tensor_convert.h"

namespace mvs2 {
namespace network {
namespace {

constexpr double kGiB = 1024.0 * 1024.0 * 1024.0;

double SecondsSince(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

int64_t TensorBytes(const torch::Tensor& t) {
  return t.defined() ? static_cast<int64_t>(t.numel()) * static_cast<int64_t>(t.element_size()) : 0;
}

int64_t FeatureBytes(const Features& f) {
  return TensorBytes(f.matching) + TensorBytes(f.guidance) + TensorBytes(f.fine);
}

// The checkpoint's model, rebuilt with another plane count when asked (no weight depends on D).
MVS2Net LoadModel(const std::string& path, const c10::Device& device, int num_depths) {
  MVS2Net loaded = LoadCheckpoint(path, device);
  if (num_depths == 0 || num_depths == loaded->options().num_depths) return loaded;
  NetworkOptions changed = loaded->options();
  changed.num_depths = num_depths;
  MVS2Net model(changed);
  torch::NoGradGuard no_grad;
  const auto source = loaded->named_parameters(true);
  for (auto& item : model->named_parameters(true)) item.value().copy_(source[item.key()]);
  const auto source_buffers = loaded->named_buffers(true);
  for (auto& item : model->named_buffers(true)) item.value().copy_(source_buffers[item.key()]);
  model->to(device);
  model->eval();
  return model;
}

// Least-recently-used features by view index, bounded by bytes. An entry larger than the whole budget is not
// kept. Callers hold their own references to the tensors they use, so an eviction never frees features a
// forward pass still needs.
class FeatureCache {
 public:
  explicit FeatureCache(int64_t capacity_bytes) : capacity_(capacity_bytes) {}

  bool Get(int view, Features* out) {
    auto it = index_.find(view);
    if (it == index_.end()) return false;
    entries_.splice(entries_.begin(), entries_, it->second);
    *out = it->second->features;
    return true;
  }

  void Put(int view, const Features& features) {
    const int64_t bytes = FeatureBytes(features);
    if (capacity_ >= 0 && bytes > capacity_) return;
    entries_.push_front({view, features, bytes});
    index_[view] = entries_.begin();
    bytes_ += bytes;
    while (capacity_ >= 0 && bytes_ > capacity_) {
      bytes_ -= entries_.back().bytes;
      index_.erase(entries_.back().view);
      entries_.pop_back();
    }
    peak_ = std::max(peak_, bytes_);
  }

  int64_t peak_bytes() const { return peak_; }

 private:
  struct Entry {
    int view;
    Features features;
    int64_t bytes;
  };
  int64_t capacity_;  // < 0: unbounded
  int64_t bytes_ = 0, peak_ = 0;
  std::list<Entry> entries_;
  std::unordered_map<int, std::list<Entry>::iterator> index_;
};

// The most raw depth maps the second pass keeps at once (a 1600x1200 map is 7.7 MB).
constexpr size_t kMaxCachedDepthMaps = 32;

// Small LRU of raw depth maps for the second pass.
class DepthCache {
 public:
  DepthCache(const DepthLoader& loader, size_t capacity) : loader_(loader), capacity_(std::max<size_t>(1, capacity)) {}

  const DepthMap& Get(int view) {
    for (auto it = entries_.begin(); it != entries_.end(); ++it) {
      if (it->first == view) {
        entries_.splice(entries_.begin(), entries_, it);
        return entries_.front().second;
      }
    }
    entries_.emplace_front(view, loader_(view));
    if (entries_.size() > capacity_) entries_.pop_back();
    return entries_.front().second;
  }
  // Room for at least n maps (a reference and the neighbours it is checked against).
  void Reserve(size_t n) { capacity_ = std::max(capacity_, n); }

 private:
  const DepthLoader& loader_;
  size_t capacity_;
  std::list<std::pair<int, DepthMap>> entries_;
};

}  // namespace

void SceneInferenceOptions::Check() const {
  MVS2_CHECK(!checkpoint_path.empty(), "SceneInferenceOptions.checkpoint_path is empty: the network needs weights");
  MVS2_CHECK(num_depths == 0 || num_depths >= 2,
             "SceneInferenceOptions.num_depths must be 0 (the checkpoint's) or at least 2, got " << num_depths);
  MVS2_CHECK(num_views >= 0, "SceneInferenceOptions.num_views must be 0 (the checkpoint's) or at least 1, got "
                                 << num_views);
  MVS2_CHECK(feature_cache_bytes >= -1,
             "SceneInferenceOptions.feature_cache_bytes must be -1 (auto) or >= 0, got " << feature_cache_bytes);
  MVS2_CHECK(plane_chunk >= 0, "SceneInferenceOptions.plane_chunk must be >= 0, got " << plane_chunk);
  MVS2_CHECK(filter_views >= -1,
             "SceneInferenceOptions.filter_views must be -1 (all neighbours), 0 (the sources) or more, got "
                 << filter_views);
  consistency.Check();
}

struct SceneInference::Impl {
  SceneInferenceOptions options;
  c10::Device device{c10::kCPU};
  MVS2Net model{nullptr};
  SceneInferenceStats stats;
  int64_t cache_bytes = -1;  // < 0: unbounded

  std::ostream& log() const { return options.log != nullptr ? *options.log : std::cout; }
  int64_t BudgetBytes() const {
    return options.memory_budget_gb > 0 ? static_cast<int64_t>(options.memory_budget_gb * kGiB) : -1;
  }
};

SceneInference::SceneInference(const SceneInferenceOptions& options) : impl_(new Impl) {
  UseLargeBlockAllocator();
  options.Check();
  impl_->options = options;
  impl_->device = ResolveDevice(options.device);
  SetTorchThreads(options.num_threads);
  impl_->model = LoadModel(options.checkpoint_path, impl_->device, options.num_depths);
  // 0: the sources of the groups the weights were trained on. More hurt the shipped weights (trained with
  // N = 3): on the held-out scenes of bench/run_depth_bench.sh, Abs Rel 0.064 with 2 sources, 0.115 with 4.
  if (impl_->options.num_views == 0) {
    impl_->options.num_views = std::max(1, static_cast<int>(impl_->model->options().num_views) - 1);
  }
  const int64_t budget = impl_->BudgetBytes();
  if (options.feature_cache_bytes >= 0) {
    impl_->cache_bytes = options.feature_cache_bytes;
  } else {
    impl_->cache_bytes = budget < 0 ? -1 : budget / 8;
  }
  impl_->stats.min_plane_chunk = impl_->model->options().num_depths;
}

SceneInference::~SceneInference() = default;

const NetworkOptions& SceneInference::network_options() const { return impl_->model->options(); }
const SceneInferenceStats& SceneInference::stats() const { return impl_->stats; }

std::vector<int> SceneInference::SourcesOf(const View& view) const {
  const size_t n = std::min(view.neighbors.size(), static_cast<size_t>(impl_->options.num_views));
  return std::vector<int>(view.neighbors.begin(), view.neighbors.begin() + n);
}

std::vector<int> SceneInference::FilterSourcesOf(const View& view) const {
  const int wanted = impl_->options.filter_views;
  const size_t n = wanted < 0 ? view.neighbors.size()
                              : std::min(view.neighbors.size(),
                                         static_cast<size_t>(std::max(wanted, impl_->options.num_views)));
  return std::vector<int>(view.neighbors.begin(), view.neighbors.begin() + n);
}

int64_t SceneInference::EstimateReferenceBytes(int width, int height, int num_sources, int plane_chunk) const {
  const NetworkOptions& net = impl_->model->options();
  const int64_t r = kNetworkStride;
  const int64_t pixels = ((height + r - 1) / r) * ((width + r - 1) / r);
  const int64_t full_pixels = static_cast<int64_t>(width) * height;
  const int64_t D = net.num_depths, F = net.feature_channels, c = net.regularizer_channels;
  const int64_t chunk = plane_chunk <= 0 ? D : std::min<int64_t>(plane_chunk, D);
  // Floats per voxel, counted from the tensors alive at the peak of each stage:
  // warp + variance of one chunk: per source the projected points (x, y, z, pixel x/y, validity), the grid
  // and its masked copy, the warped features and their squares; per plane the count, mean, mean of squares,
  // variance and the concatenated chunk.
  const int64_t warp_per_plane = pixels * (num_sources * (14 + 2 * F) + 5 * F + 3);
  // The cost volume (F + 1 channels) until the U-Net's first conv has read it (CostRegularizer::
  // ForwardInference); at the finest scale that conv's output (c) and, at the end, the skip and the last
  // upsampling's conv output (2c), its coarser scales about c more in all, then the logits, softmax and
  // confidence window (about 4).
  const int64_t volume = pixels * D * (F + 1);
  const int64_t regularizer = pixels * D * (2 * c + 4);
  const int64_t chunked_warp = warp_per_plane * chunk + (chunk < D ? volume : 0);
  // The full-resolution stages (2D features at scale 1 and 1/2, guided upsampling) come before and after.
  const int64_t full_resolution = full_pixels * 8 * net.base_channels;
  // 1.3: allocator slack between the differently sized blocks of the stages (the heap is never trimmed, see
  // core/startup.h), measured with bench/network_bench at 1600x1200.
  return 4 * (std::max(chunked_warp, volume + regularizer) * 13 / 10 + full_resolution);
}

int SceneInference::PlaneChunkFor(int width, int height, int num_sources) const {
  const int D = impl_->model->options().num_depths;
  if (impl_->options.plane_chunk > 0) return std::min(impl_->options.plane_chunk, D);
  const int64_t budget = impl_->BudgetBytes();
  if (budget < 0) return D;
  // The cache may fill to its bound while a reference runs.
  const int64_t available = budget - std::max<int64_t>(impl_->cache_bytes, 0);
  if (EstimateReferenceBytes(width, height, num_sources, D) <= available) return D;
  // Halve until the chunked warp fits (or one plane is left: the U-Net's share cannot be chunked).
  int chunk = D;
  while (chunk > 1 && EstimateReferenceBytes(width, height, num_sources, chunk) > available) chunk = (chunk + 1) / 2;
  return chunk;
}

void SceneInference::PredictRaw(const ViewSet& views, const std::vector<int>& references, const ImageLoader& images,
                                const std::function<void(int view, RawViewDepth&& result)>& sink) {
  Impl& impl = *impl_;
  const auto start = std::chrono::steady_clock::now();
  torch::NoGradGuard no_grad;
  FeatureCache cache(impl.cache_bytes);
  const c10::Device device = impl.device;
  StageTimings timings;

  // Features of one view, from the cache or computed (one image at a time, so the same either way).
  auto features_of = [&](int v, int* width, int* height) {
    const View& view = views[v];
    *width = view.camera.width();
    *height = view.camera.height();
    Features f;
    if (cache.Get(v, &f)) {
      ++impl.stats.feature_cache_hits;
      return f;
    }
    const RgbImage image = images(v);
    MVS2_CHECK(image.width() == view.camera.width() && image.height() == view.camera.height(),
               "scene inference: image of view '" << view.name << "' is " << image.width() << "x" << image.height()
                                                  << ", its camera " << view.camera.ToString());
    f = impl.model->ExtractFeatures(ImageTensor(image).unsqueeze(0).to(device), &timings);
    ++impl.stats.feature_computations;
    cache.Put(v, f);
    return f;
  };

  std::unique_ptr<Progress> progress;
  if (impl.options.verbose) {
    ProgressOptions progress_options;
    progress_options.stream = &impl.log();
    progress_options.terminal = 1;  // a line per view, also in logs
    progress.reset(new Progress("depth", references.size(), progress_options));
  }
  for (const int ref : references) {
    MVS2_CHECK(ref >= 0 && static_cast<size_t>(ref) < views.size(),
               "scene inference: reference index " << ref << " outside the " << views.size() << " views");
    const View& view = views[ref];
    MVS2_CHECK(view.HasDepthRange(), "scene inference: view '" << view.name << "' has no depth range ["
                                                                << view.depth_min << ", " << view.depth_max << "]");
    const std::vector<int> sources = SourcesOf(view);
    MVS2_CHECK(!sources.empty(), "scene inference: view '" << view.name << "' has no neighbours to match against");
    const auto view_start = std::chrono::steady_clock::now();

    ReferenceInput input;
    int width = 0, height = 0;
    input.ref = features_of(ref, &width, &height);
    input.width = width;
    input.height = height;
    std::vector<torch::Tensor> K_src, T_src;
    for (const int s : sources) {
      int sw = 0, sh = 0;
      const Features f = features_of(s, &sw, &sh);
      // Neighbouring sources of one size share a grid_sample call.
      if (!input.src_matching.empty() && input.src_matching.back().size(2) == f.matching.size(2) &&
          input.src_matching.back().size(3) == f.matching.size(3)) {
        input.src_matching.back() = torch::cat({input.src_matching.back(), f.matching}, 0);
      } else {
        input.src_matching.push_back(f.matching);
      }
      K_src.push_back(MapConventionIntrinsics(views[s].camera));
      T_src.push_back(PoseTensor(views[s].pose));
    }
    input.K_ref = MapConventionIntrinsics(view.camera).to(device);
    input.K_src = torch::stack(K_src).to(device);
    input.world_to_ref = PoseTensor(view.pose).to(device);
    input.world_to_src = torch::stack(T_src).to(device);
    input.depth_min = torch::tensor({static_cast<float>(view.depth_min)}).to(device);
    input.depth_max = torch::tensor({static_cast<float>(view.depth_max)}).to(device);

    const int chunk = PlaneChunkFor(width, height, static_cast<int>(sources.size()));
    impl.stats.min_plane_chunk = std::min(impl.stats.min_plane_chunk, chunk);
    const ReferenceOutput out = impl.model->ForwardReference(input, chunk, &timings);
    RawViewDepth result;
    result.depth = TensorToMap(out.depth[0][0]);
    result.confidence = TensorToMap(out.confidence[0][0]);
    result.seconds = SecondsSince(view_start);
    ++impl.stats.num_references;
    std::ostringstream item;
    item << view.name << " (" << sources.size() << " sources, " << Progress::FormatDuration(result.seconds) << ")";
    sink(ref, std::move(result));
    if (progress) progress->Step(item.str());
  }
  if (progress) progress->Finish();
  impl.stats.feature_cache_peak_bytes = std::max(impl.stats.feature_cache_peak_bytes, cache.peak_bytes());
  impl.stats.raw_seconds += SecondsSince(start);
  impl.stats.features_s += timings.features_s;
  impl.stats.warping_s += timings.warping_s;
  impl.stats.regularization_s += timings.regularization_s;
  impl.stats.refinement_s += timings.refinement_s;
}

void SceneInference::FilterGeometric(const ViewSet& views, const std::vector<int>& references,
                                     const DepthLoader& raw_depths,
                                     const std::function<void(int view, GeometricViewDepth&& result)>& sink) {
  Impl& impl = *impl_;
  const auto start = std::chrono::steady_clock::now();
  DepthCache cache(raw_depths, static_cast<size_t>(impl.options.num_views) + 1);
  std::unique_ptr<Progress> progress;
  if (impl.options.verbose) {
    ProgressOptions progress_options;
    progress_options.stream = &impl.log();
    progress_options.terminal = 1;
    progress.reset(new Progress("geometric filter", references.size(), progress_options));
  }
  for (const int ref : references) {
    const View& view = views[ref];
    const std::vector<int> checked = FilterSourcesOf(view);
    // The reference and its checked neighbours at once, up to kMaxCachedDepthMaps (a patch-match.cfg may list
    // every image of a large scene; beyond that the maps are read again for each reference).
    cache.Reserve(std::min(checked.size() + 1, kMaxCachedDepthMaps));
    const DepthMap raw = cache.Get(ref);
    MVS2_CHECK(!raw.empty(), "geometric filter: view '" << view.name << "' has no raw depth map");
    MVS2_CHECK(raw.width() == view.camera.width() && raw.height() == view.camera.height(),
               "geometric filter: depth map of view '" << view.name << "' is " << raw.width() << "x" << raw.height()
                                                       << ", its camera " << view.camera.ToString());
    GeometricViewDepth result;
    const int w = raw.width(), h = raw.height();
    ConsistencyOptions consistency = impl.options.consistency;
    consistency.min_consistent_views = std::min(consistency.min_consistent_views, static_cast<int>(checked.size()));
    // One neighbour at a time (network/geometric_filter.h).
    std::vector<uint16_t> count(static_cast<size_t>(w) * h, 0);
    for (const int s : checked) {
      const DepthMap& d = cache.Get(s);
      if (d.empty()) continue;
      MVS2_CHECK(d.width() == views[s].camera.width() && d.height() == views[s].camera.height(),
                 "geometric filter: depth map of view '" << views[s].name << "' is " << d.width() << "x"
                                                         << d.height() << ", its camera "
                                                         << views[s].camera.ToString());
      Mask mask = ConsistentWithNeighbour(raw, view.camera, view.pose, d, views[s].camera, views[s].pose, consistency,
                                          impl.options.num_threads);
      for (size_t p = 0; p < count.size(); ++p) count[p] += mask.data()[p];
      result.sources.push_back(s);
      result.consistent_with.push_back(std::move(mask));
    }
    result.depth = DepthMap(w, h, 0.0f);
    result.occlusion = DepthMap(w, h, 0.0f);
    result.consistent_views = DepthMap(w, h, 0.0f);
    for (size_t p = 0; p < count.size(); ++p) {
      const float z = raw.data()[p];
      if (!(z > 0.0f)) continue;
      const bool valid = count[p] >= consistency.min_consistent_views;
      result.depth.data()[p] = valid ? z : 0.0f;
      result.occlusion.data()[p] = valid ? 0.0f : 1.0f;
      result.consistent_views.data()[p] = count[p];
    }
    sink(ref, std::move(result));
    if (progress) progress->Step(view.name);
  }
  if (progress) progress->Finish();
  impl.stats.geometric_seconds += SecondsSince(start);
}

}  // namespace network
}  // namespace mvs2
