#include "network/training.h"

#include <cctype>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <mutex>
#include <ostream>
#include <sstream>

#include <ATen/CPUGeneratorImpl.h>
#include <torch/torch.h>

#include "core/error.h"
#include "core/file_io.h"
#include "network/checkpoint.h"
#include "network/device.h"
#include "network/large_block_allocator.h"
#include "network/model.h"
#include "network/losses.h"
#include "network/tensor_convert.h"

namespace mvs2 {
namespace network {
namespace {

constexpr char kStateFormat[] = "MVS2 trainer state 1";

std::string Exact(double value) {
  char buffer[64];
  std::snprintf(buffer, sizeof(buffer), "%.17g", value);
  return buffer;
}

double ParseDouble(const std::string& what, const std::string& key, const std::string& text) {
  std::istringstream in(text);
  double value = 0.0;
  in >> value;
  MVS2_CHECK(!in.fail() && in.eof(), what << ": value of '" << key << "' is not a number: '" << text << "'");
  return value;
}

// Ceil-halving of a 3x3x3 stride-2 conv with padding 1, three times: the U-Net's coarsest size.
int64_t Coarsest(int64_t size) {
  for (int k = 0; k < 3; ++k) size = (size + 1) / 2;
  return size;
}

torch::Tensor ColourTensor(const ColourMap& image) {
  return torch::from_blob(const_cast<float*>(image.data().data()), {3, image.height(), image.width()},
                          torch::kFloat32)
      .clone();
}

// map_convention: K as DepthInference builds it, so the output lines up with ground truth in core's map
// convention; training itself uses the image convention of the photometric warps.
NetworkInput MakeInput(const TrainingGroup& group, const c10::Device& device, bool map_convention) {
  std::vector<torch::Tensor> images, K, T;
  std::vector<float> lo, hi;
  for (const TrainingView& view : group.views) {
    images.push_back(ColourTensor(view.image));
    K.push_back(map_convention ? MapConventionIntrinsics(view.camera) : IntrinsicsTensor(view.camera));
    T.push_back(PoseTensor(view.pose));
    lo.push_back(static_cast<float>(view.depth_min));
    hi.push_back(static_cast<float>(view.depth_max));
  }
  NetworkInput input;
  input.images = torch::stack(images).to(device);
  input.K = torch::stack(K).to(device);
  input.world_to_cam = torch::stack(T).to(device);
  input.depth_min = torch::tensor(lo).to(device);
  input.depth_max = torch::tensor(hi).to(device);
  return input;
}

std::string LossHistoryText(const std::vector<LossRecord>& history) {
  std::ostringstream out;
  for (const LossRecord& record : history) {
    out << record.iteration << " " << Exact(record.learning_rate) << " " << Exact(record.seconds);
    for (const auto& term : record.losses) out << " " << term.first << "=" << Exact(term.second);
    out << "\n";
  }
  return out.str();
}

std::vector<LossRecord> ParseLossHistory(const std::string& path, const std::string& text) {
  std::vector<LossRecord> history;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty()) continue;
    std::istringstream fields(line);
    LossRecord record;
    fields >> record.iteration >> record.learning_rate >> record.seconds;
    MVS2_CHECK(!fields.fail(), "trainer state " << path << ": bad loss history line '" << line << "'");
    std::string item;
    while (fields >> item) {
      const size_t eq = item.find('=');
      MVS2_CHECK(eq != std::string::npos, "trainer state " << path << ": bad loss term '" << item << "'");
      record.losses.emplace_back(item.substr(0, eq),
                                 ParseDouble("trainer state " + path, item.substr(0, eq), item.substr(eq + 1)));
    }
    history.push_back(record);
  }
  return history;
}

std::string ValidationHistoryText(const std::vector<ValidationResult>& history) {
  std::ostringstream out;
  for (const ValidationResult& v : history) {
    out << v.iteration << " " << Exact(v.abs_rel) << " " << Exact(v.delta_125) << " " << v.num_pixels << " "
        << v.num_groups << " " << Exact(v.seconds) << "\n";
  }
  return out.str();
}

std::vector<ValidationResult> ParseValidationHistory(const std::string& path, const std::string& text) {
  std::vector<ValidationResult> history;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty()) continue;
    std::istringstream fields(line);
    ValidationResult v;
    fields >> v.iteration >> v.abs_rel >> v.delta_125 >> v.num_pixels >> v.num_groups >> v.seconds;
    MVS2_CHECK(!fields.fail(), "trainer state " << path << ": bad validation history line '" << line << "'");
    history.push_back(v);
  }
  return history;
}

std::string ReadString(torch::serialize::InputArchive& archive, const std::string& path, const std::string& key) {
  c10::IValue value;
  MVS2_CHECK(archive.try_read(key, value) && value.isString(), "trainer state " << path << ": no '" << key << "'");
  return value.toStringRef();
}

}  // namespace

void TrainingGroup::Check(const std::string& what) const {
  MVS2_CHECK(views.size() >= 2, what << ": a group needs at least 2 views, got " << views.size());
  const int width = views[0].image.width(), height = views[0].image.height();
  for (const TrainingView& view : views) {
    MVS2_CHECK(!view.image.empty(), what << ": view '" << view.name << "' has no image");
    MVS2_CHECK(view.image.width() == width && view.image.height() == height,
               what << ": view '" << view.name << "' is " << view.image.width() << "x" << view.image.height()
                    << ", view '" << views[0].name << "' " << width << "x" << height
                    << "; a group's images must have one size");
    MVS2_CHECK(view.camera.IsPinholeFamily() && view.camera.width() == width && view.camera.height() == height,
               what << ": view '" << view.name << "' has camera " << view.camera.ToString() << " for a " << width
                    << "x" << height << " image");
    MVS2_CHECK(view.depth_min > 0.0 && view.depth_max > view.depth_min,
               what << ": view '" << view.name << "' has no depth range [" << view.depth_min << ", "
                    << view.depth_max << "]");
    MVS2_CHECK(view.gt_depth.empty() || (view.gt_depth.width() == width && view.gt_depth.height() == height),
               what << ": view '" << view.name << "' has a " << view.gt_depth.width() << "x"
                    << view.gt_depth.height() << " ground-truth depth for a " << width << "x" << height
                    << " image");
  }
}

void TrainerOptions::Check() const {
  network.Check();
  loss.Check();
  MVS2_CHECK(std::isfinite(learning_rate) && learning_rate > 0.0,
             "TrainerOptions.learning_rate must be positive, got " << learning_rate);
  MVS2_CHECK(rmsprop_alpha > 0.0 && rmsprop_alpha < 1.0,
             "TrainerOptions.rmsprop_alpha must be in (0, 1), got " << rmsprop_alpha);
  MVS2_CHECK(rmsprop_eps > 0.0, "TrainerOptions.rmsprop_eps must be positive, got " << rmsprop_eps);
  MVS2_CHECK(lr_decay > 0.0 && lr_decay <= 1.0, "TrainerOptions.lr_decay must be in (0, 1], got " << lr_decay);
  MVS2_CHECK(lr_decay_every > 0, "TrainerOptions.lr_decay_every must be positive, got " << lr_decay_every);
  MVS2_CHECK(std::isfinite(grad_clip_norm), "TrainerOptions.grad_clip_norm must be finite, got " << grad_clip_norm);
  MVS2_CHECK(!device.empty(), "TrainerOptions.device is empty");
}

std::string TrainerOptions::ToText() const {
  std::ostringstream out;
  std::istringstream network_lines(network.ToText());
  std::string line;
  while (std::getline(network_lines, line)) {
    if (!line.empty()) out << "network." << line << "\n";
  }
  std::istringstream loss_lines(loss.ToText());
  while (std::getline(loss_lines, line)) {
    if (!line.empty()) out << "loss." << line << "\n";
  }
  out << "learning_rate=" << Exact(learning_rate) << "\n"
      << "rmsprop_alpha=" << Exact(rmsprop_alpha) << "\n"
      << "rmsprop_eps=" << Exact(rmsprop_eps) << "\n"
      << "lr_decay=" << Exact(lr_decay) << "\n"
      << "lr_decay_every=" << lr_decay_every << "\n"
      << "grad_clip_norm=" << Exact(grad_clip_norm) << "\n"
      << "device=" << device << "\n"
      << "num_threads=" << num_threads << "\n"
      << "seed=" << seed << "\n";
  return out.str();
}

TrainerOptions TrainerOptions::FromText(const std::string& text) {
  std::map<std::string, std::string> values;
  std::string network_text, loss_text;
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty()) continue;
    const size_t eq = line.find('=');
    MVS2_CHECK(eq != std::string::npos, "trainer options: line without '=': '" << line << "'");
    const std::string key = line.substr(0, eq);
    if (key.rfind("network.", 0) == 0) {
      network_text += line.substr(8) + "\n";
      continue;
    }
    if (key.rfind("loss.", 0) == 0) {
      loss_text += line.substr(5) + "\n";
      continue;
    }
    MVS2_CHECK(values.emplace(key, line.substr(eq + 1)).second, "trainer options: duplicate key '" << key << "'");
  }
  TrainerOptions options;
  options.network = NetworkOptions::FromText(network_text);
  options.loss = LossOptions::FromText(loss_text);
  auto take = [&values](const char* key) {
    auto it = values.find(key);
    MVS2_CHECK(it != values.end(), "trainer options: missing key '" << key << "'");
    const std::string value = it->second;
    values.erase(it);
    return value;
  };
  auto number = [&](const char* key) { return ParseDouble("trainer options", key, take(key)); };
  options.learning_rate = number("learning_rate");
  options.rmsprop_alpha = number("rmsprop_alpha");
  options.rmsprop_eps = number("rmsprop_eps");
  options.lr_decay = number("lr_decay");
  // Counts are integers in range before they are cast (a cast of 1e300 is undefined).
  auto count = [&](const char* key, double lo, double hi) {
    const double v = number(key);
    MVS2_CHECK(v == std::floor(v) && v >= lo && v <= hi,
               "trainer options: value of '" << key << "' must be an integer in [" << lo << ", " << hi << "], got " << v);
    return v;
  };
  options.lr_decay_every = static_cast<int64_t>(count("lr_decay_every", 1, 1e15));
  options.grad_clip_norm = number("grad_clip_norm");
  options.device = take("device");
  options.num_threads = static_cast<int>(count("num_threads", -1, 4096));
  const std::string seed = take("seed");
  errno = 0;
  char* end = nullptr;
  options.seed = std::strtoull(seed.c_str(), &end, 10);
  MVS2_CHECK(!seed.empty() && std::isdigit(static_cast<unsigned char>(seed[0])) && *end == '\0' && errno == 0,
             "trainer options: value of 'seed' is not an unsigned 64-bit integer: '" << seed << "'");
  MVS2_CHECK(values.empty(), "trainer options: unknown key '" << values.begin()->first << "'");
  options.Check();
  return options;
}

double LearningRateAt(const TrainerOptions& options, int64_t iteration) {
  const int64_t decays = std::max<int64_t>(0, iteration / options.lr_decay_every - 1);
  return options.learning_rate * std::pow(options.lr_decay, static_cast<double>(decays));
}

void CheckTrainingSize(const NetworkOptions& options, int width, int height) {
  const int64_t h = (height + kNetworkStride - 1) / kNetworkStride;
  const int64_t w = (width + kNetworkStride - 1) / kNetworkStride;
  MVS2_CHECK(Coarsest(options.num_depths) >= 2 && Coarsest(h) >= 2 && Coarsest(w) >= 2,
             "training size " << width << "x" << height << " with " << options.num_depths
                              << " depth planes leaves the 3D U-Net's coarsest level " << Coarsest(options.num_depths)
                              << "x" << Coarsest(h) << "x" << Coarsest(w)
                              << " (D x h x w): BatchNorm needs at least 2 voxels per axis there, so images need at "
                                 "least 36x36 pixels and at least 9 planes");
}

struct Trainer::Impl {
  TrainerOptions options;
  c10::Device device{c10::kCPU};
  MVS2Net model{nullptr};
  std::unique_ptr<torch::optim::RMSprop> optimizer;
  int64_t iteration = 0;
  std::vector<LossRecord> loss_history;
  std::vector<ValidationResult> validation_history;

  void Build(const TrainerOptions& trainer_options) {
    trainer_options.Check();
    options = trainer_options;
    device = ResolveDevice(options.device);
    SetTorchThreads(options.num_threads);
    torch::manual_seed(options.seed);
    model = MVS2Net(options.network);
    model->to(device);
    model->train();
    optimizer = std::make_unique<torch::optim::RMSprop>(
        model->parameters(),
        torch::optim::RMSpropOptions(options.learning_rate).alpha(options.rmsprop_alpha).eps(options.rmsprop_eps));
  }
};

Trainer::Trainer() : impl_(new Impl) {}

Trainer::Trainer(const TrainerOptions& options) : impl_(new Impl) {
  UseLargeBlockAllocator();
  impl_->Build(options);
}

Trainer::~Trainer() = default;

int64_t Trainer::iteration() const { return impl_->iteration; }
const TrainerOptions& Trainer::options() const { return impl_->options; }
const std::vector<LossRecord>& Trainer::loss_history() const { return impl_->loss_history; }
const std::vector<ValidationResult>& Trainer::validation_history() const { return impl_->validation_history; }

LossValues Trainer::Step(const TrainingGroup& group) {
  const auto start = std::chrono::steady_clock::now();
  group.Check("training group");
  CheckTrainingSize(impl_->options.network, group.views[0].image.width(), group.views[0].image.height());
  const double lr = LearningRateAt(impl_->options, impl_->iteration);
  for (auto& param_group : impl_->optimizer->param_groups()) {
    static_cast<torch::optim::RMSpropOptions&>(param_group.options()).lr(lr);
  }
  impl_->model->train();
  const NetworkInput input = MakeInput(group, impl_->device, /*map_convention=*/false);
  impl_->optimizer->zero_grad();
  const NetworkOutput output = impl_->model->forward(input);
  const auto forward_end = std::chrono::steady_clock::now();
  const LossTerms loss = ComputeUnsupervisedLoss(input, output, impl_->options.loss);
  const torch::Tensor& total = loss.total;
  const auto& terms = loss.terms;
  MVS2_CHECK(std::isfinite(total.item<double>()),
             "trainer: the loss is not finite at iteration " << impl_->iteration << " (" << total.item<double>() << ")");
  const auto loss_end = std::chrono::steady_clock::now();
  total.backward();
  if (impl_->options.grad_clip_norm > 0.0) {
    torch::nn::utils::clip_grad_norm_(impl_->model->parameters(), impl_->options.grad_clip_norm);
  }
  impl_->optimizer->step();

  LossRecord record;
  record.iteration = impl_->iteration;
  record.learning_rate = lr;
  record.losses.emplace_back("total", total.item<double>());
  for (const auto& term : terms) record.losses.emplace_back(term.first, term.second.item<double>());
  const auto end = std::chrono::steady_clock::now();
  record.seconds = std::chrono::duration<double>(end - start).count();
  record.forward_seconds = std::chrono::duration<double>(forward_end - start).count();
  record.loss_seconds = std::chrono::duration<double>(loss_end - forward_end).count();
  record.backward_seconds = std::chrono::duration<double>(end - loss_end).count();
  impl_->loss_history.push_back(record);
  ++impl_->iteration;
  return record.losses;
}

ValidationResult Trainer::Validate(const std::vector<TrainingGroup>& groups) {
  const auto start = std::chrono::steady_clock::now();
  MVS2_CHECK(!groups.empty(), "validation: no groups");
  impl_->model->eval();
  torch::NoGradGuard no_grad;
  double abs_rel_sum = 0.0, delta_sum = 0.0;
  int64_t pixels = 0;
  for (size_t g = 0; g < groups.size(); ++g) {
    const TrainingGroup& group = groups[g];
    group.Check("validation group " + std::to_string(g));
    std::vector<torch::Tensor> gt;
    for (const TrainingView& view : group.views) {
      MVS2_CHECK(!view.gt_depth.empty(),
                 "validation group " << g << ": view '" << view.name << "' has no ground-truth depth");
      gt.push_back(MapTensor(view.gt_depth));
    }
    const NetworkInput input = MakeInput(group, impl_->device, /*map_convention=*/true);
    const torch::Tensor depth = impl_->model->forward(input).depth.squeeze(1).to(torch::kCPU);  // (N, H, W)
    const torch::Tensor truth = torch::stack(gt);
    const torch::Tensor valid = (truth > 0) & (depth > 0);
    const torch::Tensor d = depth.masked_select(valid).to(torch::kDouble);
    const torch::Tensor t = truth.masked_select(valid).to(torch::kDouble);
    if (d.numel() == 0) continue;
    abs_rel_sum += ((d - t).abs() / t).sum().item<double>();
    delta_sum += (torch::max(d / t, t / d) < 1.25).sum().item<double>();
    pixels += d.numel();
  }
  impl_->model->train();
  MVS2_CHECK(pixels > 0, "validation: no pixel has both a ground-truth and a predicted depth in " << groups.size()
                                                                                                  << " groups");
  ValidationResult result;
  result.iteration = impl_->iteration;
  result.abs_rel = abs_rel_sum / static_cast<double>(pixels);
  result.delta_125 = delta_sum / static_cast<double>(pixels);
  result.num_pixels = pixels;
  result.num_groups = static_cast<int>(groups.size());
  result.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  impl_->validation_history.push_back(result);
  return result;
}

void Trainer::SaveState(const std::string& path) const {
  torch::serialize::OutputArchive archive;
  archive.write("format", c10::IValue(std::string(kStateFormat)));
  archive.write("options", c10::IValue(impl_->options.ToText()));
  archive.write("iteration", c10::IValue(impl_->iteration));
  archive.write("loss_history", c10::IValue(LossHistoryText(impl_->loss_history)));
  archive.write("validation_history", c10::IValue(ValidationHistoryText(impl_->validation_history)));
  {
    at::Generator generator = at::detail::getDefaultCPUGenerator();
    std::lock_guard<std::mutex> lock(generator.mutex());
    archive.write("torch_rng", generator.get_state());
  }
  torch::serialize::OutputArchive model_archive;
  impl_->model->save(model_archive);
  archive.write("model", model_archive);
  torch::serialize::OutputArchive optimizer_archive;
  impl_->optimizer->save(optimizer_archive);
  archive.write("optimizer", optimizer_archive);
  WriteFileAtomic(path, [&](std::ostream& out) { archive.save_to(out); });
}

namespace {

// Tensors are loaded onto `device` whatever device they were saved from: a state of a CUDA run resumes on a
// CPU-only machine and the other way round (LibTorch otherwise restores each tensor to its saved device).
torch::serialize::InputArchive OpenState(const std::string& path, const std::string& bytes, const c10::Device& device) {
  torch::serialize::InputArchive archive;
  try {
    archive.load_from(bytes.data(), bytes.size(), device);
  } catch (const c10::Error& e) {
    MVS2_THROW("trainer state " << path << " cannot be read: " << e.what_without_backtrace());
  }
  MVS2_CHECK(ReadString(archive, path, "format") == kStateFormat,
             "trainer state " << path << " is not an MVS2 trainer state of this version");
  return archive;
}

TrainerOptions StateOptions(const std::string& path, torch::serialize::InputArchive& archive) {
  try {
    return TrainerOptions::FromText(ReadString(archive, path, "options"));
  } catch (const Error& e) {
    MVS2_THROW("trainer state " << path << ": bad options: " << e.what());
  }
}

}  // namespace

TrainerOptions Trainer::ReadStateOptions(const std::string& state_path) {
  const std::string bytes = ReadFile(state_path);
  torch::serialize::InputArchive archive = OpenState(state_path, bytes, c10::Device(c10::kCPU));
  return StateOptions(state_path, archive);
}

std::unique_ptr<Trainer> Trainer::Resume(const std::string& state_path, const std::string& device, int num_threads) {
  const std::string bytes = ReadFile(state_path);
  TrainerOptions options;
  {
    torch::serialize::InputArchive on_cpu = OpenState(state_path, bytes, c10::Device(c10::kCPU));
    options = StateOptions(state_path, on_cpu);
  }
  if (!device.empty()) options.device = device;
  if (num_threads != 0) options.num_threads = num_threads;
  // Read again with every tensor mapped to the device asked for (the optimiser's state too).
  torch::serialize::InputArchive archive = OpenState(state_path, bytes, ResolveDevice(options.device));
  std::unique_ptr<Trainer> trainer(new Trainer());
  trainer->impl_->Build(options);
  Impl& impl = *trainer->impl_;
  try {
    c10::IValue iteration;
    MVS2_CHECK(archive.try_read("iteration", iteration) && iteration.isInt(),
               "trainer state " << state_path << ": no 'iteration'");
    impl.iteration = iteration.toInt();
    MVS2_CHECK(impl.iteration >= 0, "trainer state " << state_path << ": iteration " << impl.iteration << " is negative");
    impl.loss_history = ParseLossHistory(state_path, ReadString(archive, state_path, "loss_history"));
    impl.validation_history =
        ParseValidationHistory(state_path, ReadString(archive, state_path, "validation_history"));
    // One loss record per step: more records than steps is a state that was edited or mixed up.
    MVS2_CHECK(impl.loss_history.size() <= static_cast<uint64_t>(impl.iteration),
               "trainer state " << state_path << ": " << impl.loss_history.size() << " loss records for "
                                << impl.iteration << " iterations");
    torch::Tensor rng_state;
    archive.read("torch_rng", rng_state);
    {
      at::Generator generator = at::detail::getDefaultCPUGenerator();
      std::lock_guard<std::mutex> lock(generator.mutex());
      generator.set_state(rng_state.to(torch::kCPU));  // the CPU generator's state, wherever it was mapped
    }
    torch::serialize::InputArchive model_archive;
    archive.read("model", model_archive);
    impl.model->load(model_archive);
    impl.model->to(impl.device);
    torch::serialize::InputArchive optimizer_archive;
    archive.read("optimizer", optimizer_archive);
    impl.optimizer->load(optimizer_archive);
  } catch (const c10::Error& e) {
    MVS2_THROW("trainer state " << state_path << " does not match its options: " << e.what_without_backtrace());
  }
  impl.model->train();
  return trainer;
}

void Trainer::ExportCheckpoint(const std::string& path) const { SaveCheckpoint(path, impl_->model); }

void Trainer::LoadWeights(const std::string& checkpoint_path) {
  network::LoadWeights(checkpoint_path, impl_->model);
  impl_->model->to(impl_->device);
  impl_->model->train();
}

}  // namespace network
}  // namespace mvs2
