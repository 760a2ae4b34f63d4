#include "network/depth_inference.h"

#include <torch/torch.h>

#include "core/error.h"
#include "network/checkpoint.h"
#include "network/consistency.h"
#include "network/device.h"
#include "network/model.h"
#include "network/tensor_convert.h"

namespace mvs2 {
namespace network {

void DepthInferenceOptions::Check() const {
  MVS2_CHECK(!checkpoint_path.empty(), "DepthInferenceOptions.checkpoint_path is empty: the network needs weights");
  MVS2_CHECK(num_depths == 0 || num_depths >= 2,
             "DepthInferenceOptions.num_depths must be 0 (the checkpoint's) or at least 2, got " << num_depths);
  consistency.Check();
}

struct DepthInference::Impl {
  DepthInferenceOptions options;
  c10::Device device{c10::kCPU};
  MVS2Net model{nullptr};
};

DepthInference::DepthInference(const DepthInferenceOptions& options) : impl_(new Impl) {
  options.Check();
  impl_->options = options;
  impl_->device = ResolveDevice(options.device);
  SetTorchThreads(options.num_threads);
  MVS2Net loaded = LoadCheckpoint(options.checkpoint_path, impl_->device);
  if (options.num_depths != 0 && options.num_depths != loaded->options().num_depths) {
    // Same weights, another plane count: nothing in the weights depends on D.
    NetworkOptions changed = loaded->options();
    changed.num_depths = options.num_depths;
    MVS2Net model(changed);
    torch::NoGradGuard no_grad;
    const auto source = loaded->named_parameters(true);
    for (auto& item : model->named_parameters(true)) item.value().copy_(source[item.key()]);
    const auto source_buffers = loaded->named_buffers(true);
    for (auto& item : model->named_buffers(true)) item.value().copy_(source_buffers[item.key()]);
    model->to(impl_->device);
    model->eval();
    loaded = model;
  }
  impl_->model = loaded;
}

DepthInference::~DepthInference() = default;

const NetworkOptions& DepthInference::network_options() const { return impl_->model->options(); }

std::vector<ViewDepth> DepthInference::Run(const std::vector<View>& views, const std::vector<RgbImage>& images) {
  MVS2_CHECK(views.size() >= 2, "depth inference: a group needs at least 2 views, got " << views.size());
  MVS2_CHECK_EQ(views.size(), images.size(), "depth inference: one image per view");
  const int width = images[0].width(), height = images[0].height();
  std::vector<torch::Tensor> rgb, K, T;
  std::vector<float> lo, hi;
  for (size_t k = 0; k < views.size(); ++k) {
    const View& view = views[k];
    MVS2_CHECK(view.HasDepthRange(), "depth inference: view '" << view.name << "' has no depth range ["
                                                                << view.depth_min << ", " << view.depth_max << "]");
    MVS2_CHECK(images[k].width() == view.camera.width() && images[k].height() == view.camera.height(),
               "depth inference: image of view '" << view.name << "' is " << images[k].width() << "x"
                                                  << images[k].height() << ", its camera " << view.camera.ToString());
    MVS2_CHECK(images[k].width() == width && images[k].height() == height,
               "depth inference: view '" << view.name << "' is " << images[k].width() << "x" << images[k].height()
                                         << ", view '" << views[0].name << "' of the same group " << width << "x"
                                         << height << "; a group's images must have one size");
    rgb.push_back(ImageTensor(images[k]));
    K.push_back(MapConventionIntrinsics(view.camera));
    T.push_back(PoseTensor(view.pose));
    lo.push_back(static_cast<float>(view.depth_min));
    hi.push_back(static_cast<float>(view.depth_max));
  }
  const c10::Device device = impl_->device;
  NetworkInput input;
  input.images = torch::stack(rgb).to(device);
  input.K = torch::stack(K).to(device);
  input.world_to_cam = torch::stack(T).to(device);
  input.depth_min = torch::tensor(lo).to(device);
  input.depth_max = torch::tensor(hi).to(device);

  torch::NoGradGuard no_grad;
  const NetworkOutput output = impl_->model->forward(input);
  const ConsistencyResult consistency =
      CrossViewConsistency(output.depth, input.K, input.world_to_cam, impl_->options.consistency);
  std::vector<ViewDepth> results(views.size());
  for (size_t k = 0; k < views.size(); ++k) {
    const int64_t i = static_cast<int64_t>(k);
    const torch::Tensor valid = consistency.valid[i];
    const torch::Tensor depth = impl_->options.filter_depth ? output.depth[i][0] * valid : output.depth[i][0];
    results[k].depth = TensorToMap(depth);
    results[k].confidence = TensorToMap(output.confidence[i][0]);
    results[k].consistent_views = TensorToMap(consistency.count[i]);
    const DepthMap valid_map = TensorToMap(valid);
    results[k].valid.Resize(width, height);
    for (int r = 0; r < height; ++r)
      for (int c = 0; c < width; ++c) results[k].valid.at(r, c) = valid_map.at(r, c) > 0.5f ? 255 : 0;
  }
  return results;
}

}  // namespace network
}  // namespace mvs2
