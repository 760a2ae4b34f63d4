#include "network/device.h"

#include <gtest/gtest.h>
#include <torch/cuda.h>

#include "core/error.h"

namespace mvs2 {
namespace network {
namespace {

TEST(DeviceTest, CpuResolves) { EXPECT_EQ(ResolveDevice("cpu"), c10::Device(c10::kCPU)); }

TEST(DeviceTest, CudaWithoutCudaIsAClearError) {
  if (torch::cuda::is_available()) GTEST_SKIP() << "CUDA is available here";
  for (const char* name : {"cuda", "cuda:0"}) {
    try {
      ResolveDevice(name);
      FAIL() << name << " resolved without CUDA";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("CUDA is not available"), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find(name), std::string::npos) << e.what();
    }
  }
}

TEST(DeviceTest, UnknownDeviceStringsAreRejected) {
  for (const char* name : {"", "gpu", "cuda:", "cuda:x", "CPU"}) {
    EXPECT_THROW(ResolveDevice(name), Error) << name;
  }
}

}  // namespace
}  // namespace network
}  // namespace mvs2
