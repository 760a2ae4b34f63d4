#include "network/large_block_allocator.h"

#include <cstdint>

#include <c10/core/CPUAllocator.h>
#include <gtest/gtest.h>
#include <torch/torch.h>

#include "core/startup.h"

namespace mvs2 {
namespace network {
namespace {

constexpr int64_t kMiB = int64_t{1} << 20;

// A float tensor of `mib` MiB.
torch::Tensor Block(int64_t mib) { return torch::empty({mib * kMiB / 4}, torch::kFloat); }

class LargeBlockAllocatorTest : public ::testing::Test {
 protected:
  void SetUp() override {
    if (kSanitizerAllocator) GTEST_SKIP() << "not installed under the sanitizers' allocator";
    ASSERT_TRUE(UseLargeBlockAllocator());
  }
};

TEST_F(LargeBlockAllocatorTest, ServesLargeBlocksFromTheRegionAndSmallOnesElsewhere) {
  const LargeBlockStats before = GetLargeBlockStats();
  EXPECT_GT(before.reserved, size_t{1} << 30);
  {
    torch::Tensor large = torch::ones({64 * kMiB / 4}, torch::kFloat);
    const LargeBlockStats during = GetLargeBlockStats();
    EXPECT_EQ(during.blocks, before.blocks + 1);
    EXPECT_GE(during.in_use, before.in_use + 64 * kMiB);
    // The memory is real and holds what is written.
    EXPECT_EQ(large.sum().item<double>(), 64.0 * kMiB / 4);
    torch::Tensor small = Block(1);
    EXPECT_EQ(GetLargeBlockStats().blocks, during.blocks);
  }
  EXPECT_EQ(GetLargeBlockStats().in_use, before.in_use);
}

TEST_F(LargeBlockAllocatorTest, ASmallBlockBetweenViewsDoesNotSplitTheNextViewsVolumes) {
  // Two "views" of a forward pass: the same sequence of large blocks, and in between a small block that
  // outlives the first view (as cached features do). The second view's blocks fall into the first's ranges.
  auto forward = [] {
    std::vector<void*> addresses;
    torch::Tensor a = Block(96), b = Block(64);
    addresses = {a.data_ptr(), b.data_ptr()};
    a = torch::Tensor();
    torch::Tensor c = Block(128);  // larger than the freed a: placed after b, not in a's range
    addresses.push_back(c.data_ptr());
    return addresses;
  };
  const std::vector<void*> first = forward();
  const size_t high_water = GetLargeBlockStats().high_water;
  torch::Tensor kept = Block(2);  // served by LibTorch's own allocator, not the region
  const std::vector<void*> second = forward();
  EXPECT_EQ(second, first);
  EXPECT_EQ(GetLargeBlockStats().high_water, high_water);
}

TEST_F(LargeBlockAllocatorTest, FreedNeighboursMergeIntoOneRange) {
  void* a_address = nullptr;
  {
    torch::Tensor a = Block(40), b = Block(40);
    a_address = a.data_ptr();
    // b directly follows a (both a whole number of huge pages).
    EXPECT_EQ(static_cast<char*>(b.data_ptr()), static_cast<char*>(a_address) + 40 * kMiB);
  }
  // Both freed: one range that holds a block of their joint size, where a was.
  torch::Tensor joint = Block(80);
  EXPECT_EQ(joint.data_ptr(), a_address);
}

TEST_F(LargeBlockAllocatorTest, RawAllocationsGoBothWays) {
  c10::Allocator* allocator = c10::GetCPUAllocator();
  const LargeBlockStats before = GetLargeBlockStats();
  void* large = allocator->raw_allocate(48 * kMiB);
  void* small = allocator->raw_allocate(4096);
  ASSERT_NE(large, nullptr);
  ASSERT_NE(small, nullptr);
  EXPECT_EQ(GetLargeBlockStats().blocks, before.blocks + 1);
  static_cast<char*>(large)[48 * kMiB - 1] = 1;
  static_cast<char*>(small)[4095] = 1;
  allocator->raw_deallocate(large);
  allocator->raw_deallocate(small);
  EXPECT_EQ(GetLargeBlockStats().in_use, before.in_use);
}

}  // namespace
}  // namespace network
}  // namespace mvs2
