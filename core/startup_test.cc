#include "core/startup.h"

#include <malloc.h>

#include <cstdlib>
#include <cstring>

#include <gtest/gtest.h>

namespace mvs2 {
namespace {

// The shared test main already called InitProcess(); a 256 MB block must then come from the heap, not mmap.
TEST(Startup, LargeBlocksComeFromTheHeap) {
  ASSERT_TRUE(KeepLargeAllocationsInHeap());
  const size_t mapped_before = mallinfo2().hblkhd;
  constexpr size_t kBytes = 256u << 20;
  char* block = static_cast<char*>(std::malloc(kBytes));
  ASSERT_NE(block, nullptr);
  std::memset(block, 1, kBytes);
  EXPECT_EQ(mallinfo2().hblkhd, mapped_before) << "the block was served by mmap";
  std::free(block);
  // Freed memory stays with the process for the next allocation.
  EXPECT_GE(mallinfo2().arena, kBytes);
}

}  // namespace
}  // namespace mvs2
