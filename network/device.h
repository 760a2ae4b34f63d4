// Device selection for the network. Only the light c10 device header is included here.
#pragma once

#include <string>

#include <c10/core/Device.h>

namespace mvs2 {
namespace network {

// "cpu", "cuda" or "cuda:K". Throws mvs2::Error naming the request when it is not a device string, or when
// it asks for CUDA and this LibTorch has no usable CUDA device (or K is out of range).
c10::Device ResolveDevice(const std::string& name);

// Threads of LibTorch's intra-op pool: -1 (or 0) means all cores, else the value itself.
void SetTorchThreads(int num_threads);

}  // namespace network
}  // namespace mvs2
