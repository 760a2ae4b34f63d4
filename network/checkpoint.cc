#include "network/checkpoint.h"

#include <algorithm>
#include <cstring>
#include <map>
#include <ostream>
#include <sstream>

#include <ATen/core/Dict.h>
#include <ATen/core/ivalue.h>
#include <ATen/core/jit_type.h>
#include <c10/util/Exception.h>
#include <torch/serialize.h>

#include "core/error.h"
#include "core/file_io.h"

namespace mvs2 {
namespace network {
namespace {

constexpr char kMagic[8] = {'M', 'V', 'S', '2', 'N', 'E', 'T', 'W'};
constexpr size_t kHeaderSize = sizeof(kMagic) + sizeof(uint32_t) + 2 * sizeof(uint64_t);

uint64_t Fnv1a(const char* data, size_t size) {
  uint64_t hash = 1469598103934665603ull;
  for (size_t i = 0; i < size; ++i) {
    hash ^= static_cast<unsigned char>(data[i]);
    hash *= 1099511628211ull;
  }
  return hash;
}

template <typename T>
void PutRaw(std::string* out, T value) {
  char bytes[sizeof(T)];
  std::memcpy(bytes, &value, sizeof(T));
  out->append(bytes, sizeof(T));
}

template <typename T>
T GetRaw(const std::string& in, size_t offset) {
  T value;
  std::memcpy(&value, in.data() + offset, sizeof(T));
  return value;
}

std::string ShapeString(const torch::Tensor& t) {
  std::ostringstream out;
  out << t.sizes() << " " << t.scalar_type();
  return out.str();
}

// Strict copy of `tensors` into the model's parameters and buffers.
void AssignStrict(const std::string& path, const std::vector<std::pair<std::string, torch::Tensor>>& tensors,
                  MVS2Net& model) {
  std::map<std::string, torch::Tensor> targets;
  for (const auto& item : model->named_parameters(/*recurse=*/true)) targets.emplace(item.key(), item.value());
  for (const auto& item : model->named_buffers(/*recurse=*/true)) targets.emplace(item.key(), item.value());
  std::map<std::string, torch::Tensor> sources;
  for (const auto& item : tensors) {
    MVS2_CHECK(sources.emplace(item.first, item.second).second,
               "checkpoint " << path << ": duplicate tensor '" << item.first << "'");
  }
  for (const auto& item : targets) {
    MVS2_CHECK(sources.count(item.first) != 0, "checkpoint " << path << ": missing parameter '" << item.first << "'");
  }
  for (const auto& item : sources) {
    auto it = targets.find(item.first);
    MVS2_CHECK(it != targets.end(), "checkpoint " << path << ": unexpected parameter '" << item.first << "'");
    MVS2_CHECK(item.second.sizes() == it->second.sizes() && item.second.scalar_type() == it->second.scalar_type(),
               "checkpoint " << path << ": parameter '" << item.first << "' is " << ShapeString(item.second)
                             << " in the file, the model expects " << ShapeString(it->second));
  }
  torch::NoGradGuard no_grad;
  for (auto& item : targets) item.second.copy_(sources.at(item.first));
}

}  // namespace

std::vector<std::pair<std::string, torch::Tensor>> NamedTensors(const torch::nn::Module& module) {
  std::vector<std::pair<std::string, torch::Tensor>> tensors;
  for (const auto& item : module.named_parameters(/*recurse=*/true)) {
    tensors.emplace_back(item.key(), item.value().detach().cpu().contiguous());
  }
  for (const auto& item : module.named_buffers(/*recurse=*/true)) {
    tensors.emplace_back(item.key(), item.value().detach().cpu().contiguous());
  }
  return tensors;
}

void WriteCheckpointFile(const std::string& path, const CheckpointContents& contents) {
  c10::Dict<std::string, at::Tensor> tensor_dict;
  for (const auto& item : contents.tensors) tensor_dict.insert(item.first, item.second.detach().cpu().contiguous());
  c10::impl::GenericDict root(c10::StringType::get(), c10::AnyType::get());
  root.insert("options", c10::IValue(contents.options_text));
  root.insert("tensors", c10::IValue(tensor_dict));
  const std::vector<char> payload = torch::pickle_save(c10::IValue(root));
  std::string header(kMagic, sizeof(kMagic));
  PutRaw<uint32_t>(&header, contents.version);
  PutRaw<uint64_t>(&header, payload.size());
  PutRaw<uint64_t>(&header, Fnv1a(payload.data(), payload.size()));
  WriteFileAtomic(path, [&](std::ostream& out) {
    out.write(header.data(), static_cast<std::streamsize>(header.size()));
    out.write(payload.data(), static_cast<std::streamsize>(payload.size()));
  });
}

CheckpointContents ReadCheckpointFile(const std::string& path) {
  const std::string bytes = ReadFile(path);
  MVS2_CHECK(bytes.size() >= kHeaderSize, "checkpoint " << path << " is truncated: " << bytes.size()
                                                        << " bytes, shorter than its " << kHeaderSize << "-byte header");
  MVS2_CHECK(std::memcmp(bytes.data(), kMagic, sizeof(kMagic)) == 0,
             "checkpoint " << path << " is not an MVS2 network checkpoint (bad magic)");
  CheckpointContents contents;
  contents.version = GetRaw<uint32_t>(bytes, sizeof(kMagic));
  MVS2_CHECK(contents.version == kCheckpointVersion, "checkpoint " << path << " has format version "
                                                                   << contents.version << ", this build reads version "
                                                                   << kCheckpointVersion);
  const uint64_t size = GetRaw<uint64_t>(bytes, sizeof(kMagic) + sizeof(uint32_t));
  const uint64_t hash = GetRaw<uint64_t>(bytes, sizeof(kMagic) + sizeof(uint32_t) + sizeof(uint64_t));
  MVS2_CHECK(bytes.size() - kHeaderSize == size, "checkpoint " << path << " is truncated or has trailing data: "
                                                               << "header says " << size << " payload bytes, file has "
                                                               << bytes.size() - kHeaderSize);
  const char* payload = bytes.data() + kHeaderSize;
  MVS2_CHECK(Fnv1a(payload, size) == hash, "checkpoint " << path << " is corrupt (payload hash mismatch)");
  c10::IValue root;
  try {
    root = torch::pickle_load(std::vector<char>(payload, payload + size));
  } catch (const c10::Error& e) {
    MVS2_THROW("checkpoint " << path << ": cannot parse the payload: " << e.what_without_backtrace());
  }
  MVS2_CHECK(root.isGenericDict(), "checkpoint " << path << ": payload is not a dictionary");
  const c10::Dict<c10::IValue, c10::IValue> dict = root.toGenericDict();
  MVS2_CHECK(dict.contains("options") && dict.at("options").isString(),
             "checkpoint " << path << ": no 'options' text");
  MVS2_CHECK(dict.contains("tensors") && dict.at("tensors").isGenericDict(),
             "checkpoint " << path << ": no 'tensors' dictionary");
  contents.options_text = dict.at("options").toStringRef();
  for (const auto& entry : dict.at("tensors").toGenericDict()) {
    MVS2_CHECK(entry.key().isString() && entry.value().isTensor(),
               "checkpoint " << path << ": 'tensors' holds an entry that is not a named tensor");
    contents.tensors.emplace_back(entry.key().toStringRef(), entry.value().toTensor());
  }
  return contents;
}

void SaveCheckpoint(const std::string& path, MVS2Net& model) {
  CheckpointContents contents;
  contents.options_text = model->options().ToText();
  contents.tensors = NamedTensors(*model);
  WriteCheckpointFile(path, contents);
}

namespace {

NetworkOptions ParseOptions(const std::string& path, const std::string& text) {
  try {
    return NetworkOptions::FromText(text);
  } catch (const Error& e) {
    MVS2_THROW("checkpoint " << path << ": bad options: " << e.what());
  }
}

}  // namespace

namespace {

// The options that size tensors, each against one tensor of the file that it sizes, before the model is built:
// a mismatch is otherwise found only after allocating the model the options describe. AssignStrict checks
// every tensor afterwards; this only has to stop what would allocate.
void CheckOptionsAgainstTensors(const std::string& path, const NetworkOptions& options,
                                const std::vector<std::pair<std::string, torch::Tensor>>& tensors) {
  struct Witness {
    const char* option;
    int value;
    const char* tensor;  // its dimension 0 is the option's value
  };
  const Witness witnesses[] = {
      {"base_channels", options.base_channels, "features.conv0a.conv.weight"},
      {"feature_channels", options.feature_channels, "features.matching_head.weight"},
      {"guidance_channels", options.guidance_channels, "features.guidance_a.conv.weight"},
      {"regularizer_channels", options.regularizer_channels, "regularizer.conv0.volume_conv.weight"},
  };
  for (const Witness& w : witnesses) {
    auto it = std::find_if(tensors.begin(), tensors.end(), [&](const auto& t) { return t.first == w.tensor; });
    MVS2_CHECK(it != tensors.end(), "checkpoint " << path << ": missing parameter '" << w.tensor << "'");
    if (it->second.dim() >= 1 && it->second.size(0) == w.value) continue;
    MVS2_THROW("checkpoint " << path << ": parameter '" << w.tensor << "' is " << ShapeString(it->second)
                             << " in the file, but option " << w.option << "=" << w.value
                             << " needs dimension 0 of " << w.value << " (the model is not built)");
  }
}

}  // namespace

MVS2Net LoadCheckpoint(const std::string& path, const c10::Device& device) {
  const CheckpointContents contents = ReadCheckpointFile(path);
  const NetworkOptions options = ParseOptions(path, contents.options_text);
  CheckOptionsAgainstTensors(path, options, contents.tensors);
  MVS2Net model(options);
  AssignStrict(path, contents.tensors, model);
  model->to(device);
  model->eval();
  return model;
}

void LoadWeights(const std::string& path, MVS2Net& model) {
  const CheckpointContents contents = ReadCheckpointFile(path);
  const NetworkOptions options = ParseOptions(path, contents.options_text);
  MVS2_CHECK(options == model->options(), "checkpoint " << path << " was saved with options\n"
                                                        << options.ToText() << "but the model has\n"
                                                        << model->options().ToText());
  AssignStrict(path, contents.tensors, model);
}

}  // namespace network
}  // namespace mvs2
