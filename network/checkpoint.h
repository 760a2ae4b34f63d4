// Network checkpoints: the weights (parameters and buffers) together with the NetworkOptions that built them
// and a format version.
//
// File layout: "MVS2NETW", uint32 format version, uint64 payload size, uint64 FNV-1a hash of the payload, then
// the payload, torch::pickle_save of {"options": text, "tensors": {name: tensor}}. The header lets a truncated
// or corrupted file be rejected before LibTorch parses anything. Loading is strict: a missing or unexpected
// tensor, a shape or type mismatch, a wrong version or magic is an mvs2::Error naming the file and the item.
#pragma once

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include <torch/types.h>

#include "network/model.h"

namespace mvs2 {
namespace network {

constexpr uint32_t kCheckpointVersion = 1;

// Writes the model's options and every parameter and buffer, atomically.
void SaveCheckpoint(const std::string& path, MVS2Net& model);

// Builds a model from the checkpoint's options and loads its weights strictly, on `device`. The model is
// returned in eval mode.
MVS2Net LoadCheckpoint(const std::string& path, const c10::Device& device = c10::Device(c10::kCPU));

// Loads the weights into an existing model; the checkpoint's options must equal the model's.
void LoadWeights(const std::string& path, MVS2Net& model);

// The raw contents, for tools and tests that write unusual files.
struct CheckpointContents {
  uint32_t version = kCheckpointVersion;
  std::string options_text;
  std::vector<std::pair<std::string, torch::Tensor>> tensors;
};
void WriteCheckpointFile(const std::string& path, const CheckpointContents& contents);
// Checks magic, version, size and hash; throws naming the file.
CheckpointContents ReadCheckpointFile(const std::string& path);

// Every parameter and buffer of a module by its dotted name, detached and on the CPU.
std::vector<std::pair<std::string, torch::Tensor>> NamedTensors(const torch::nn::Module& module);

}  // namespace network
}  // namespace mvs2
