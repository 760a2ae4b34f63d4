#include "network/device.h"

#include <ATen/Parallel.h>
#include <torch/cuda.h>

#include "core/error.h"
#include "core/thread_pool.h"

namespace mvs2 {
namespace network {

c10::Device ResolveDevice(const std::string& name) {
  if (name == "cpu") return c10::Device(c10::kCPU);
  int index = -1;
  if (name == "cuda") {
    index = 0;
  } else if (name.rfind("cuda:", 0) == 0) {
    const std::string digits = name.substr(5);
    MVS2_CHECK(!digits.empty() && digits.size() < 4 && digits.find_first_not_of("0123456789") == std::string::npos,
               "device '" << name << "': expected 'cpu', 'cuda' or 'cuda:K'");
    index = std::stoi(digits);
  } else {
    MVS2_THROW("device '" << name << "': expected 'cpu', 'cuda' or 'cuda:K'");
  }
  MVS2_CHECK(torch::cuda::is_available(),
             "device '" << name << "' requested, but CUDA is not available to LibTorch here "
                        << "(no CUDA build or no GPU); use --device cpu");
  const int count = static_cast<int>(torch::cuda::device_count());
  MVS2_CHECK(index < count, "device '" << name << "': only " << count << " CUDA device(s) present");
  return c10::Device(c10::kCUDA, static_cast<c10::DeviceIndex>(index));
}

void SetTorchThreads(int num_threads) { at::set_num_threads(EffectiveNumThreads(num_threads)); }

}  // namespace network
}  // namespace mvs2
