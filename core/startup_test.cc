#include "core/startup.h"

#include <malloc.h>
#include <sys/resource.h>

#include <cstdlib>
#include <cstring>
#include <fstream>
#include <string>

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

long MinorFaults() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return usage.ru_minflt;
}

// The heap is on transparent huge pages: touching 64 MB of a new block takes a few dozen 2 MB faults, not the
// 16384 of 4 KB pages. Skipped where the kernel has THP off.
TEST(Startup, HeapIsOnHugePages) {
  std::ifstream mode_file("/sys/kernel/mm/transparent_hugepage/enabled");
  std::string mode;
  std::getline(mode_file, mode);
  if (mode.empty() || mode.find("[never]") != std::string::npos) {
    GTEST_SKIP() << "transparent huge pages are off on this machine ('" << mode << "')";
  }
  EXPECT_GT(ReserveHeapOnHugePages(), size_t{64} << 20);
  constexpr size_t kBytes = 64u << 20;
  char* block = static_cast<char*>(std::malloc(kBytes));
  ASSERT_NE(block, nullptr);
  const long before = MinorFaults();
  std::memset(block, 1, kBytes);
  const long faults = MinorFaults() - before;
  std::free(block);
  EXPECT_LT(faults, 4096) << "64 MB took " << faults << " page faults: the heap is on 4 KB pages";
}

}  // namespace
}  // namespace mvs2
