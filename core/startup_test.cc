#include "core/startup.h"

#include <malloc.h>
#include <sys/resource.h>
#include <unistd.h>

#include <cstdlib>
#include <cstring>
#include <fstream>
#include <string>

#include <gtest/gtest.h>

namespace mvs2 {
namespace {

// The shared test main already called InitProcess(); a 256 MB block must then come from the heap, not mmap.
TEST(Startup, LargeBlocksComeFromTheHeap) {
  if (kSanitizerAllocator) GTEST_SKIP() << "AddressSanitizer's allocator replaces glibc's malloc";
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
  if (kSanitizerAllocator) GTEST_SKIP() << "AddressSanitizer's allocator replaces glibc's malloc";
  std::ifstream mode_file("/sys/kernel/mm/transparent_hugepage/enabled");
  std::string mode;
  std::getline(mode_file, mode);
  if (mode.empty() || mode.find("[never]") != std::string::npos) {
    GTEST_SKIP() << "transparent huge pages are off on this machine ('" << mode << "')";
  }
  std::ifstream overcommit_file("/proc/sys/vm/overcommit_memory");
  int overcommit = 0;
  if (overcommit_file >> overcommit && overcommit == 2) {
    GTEST_SKIP() << "strict overcommit: the heap is not reserved on huge pages by design";
  }
  // The reservation is the heap's free top (a second call finds and advises the same range). Its end is
  // fresh memory: the tests before this one touched at most the first few hundred MB of the heap.
  if (static_cast<double>(sysconf(_SC_PHYS_PAGES)) * sysconf(_SC_PAGESIZE) < 4.0 * (1 << 30)) {
    GTEST_SKIP() << "less than 4 GB of RAM: the reservation is too small to test";
  }
  const size_t reserved = ReserveHeapOnHugePages();
  ASSERT_GE(reserved, size_t{512} << 20) << "the heap was not reserved on huge pages";
  constexpr size_t kBytes = 64u << 20;
  const size_t size = reserved - (size_t{8} << 20);
  char* block = static_cast<char*>(std::malloc(size));
  ASSERT_NE(block, nullptr);
  const long before = MinorFaults();
  std::memset(block + size - kBytes, 1, kBytes);
  const long faults = MinorFaults() - before;
  std::free(block);
  EXPECT_LT(faults, 4096) << "64 MB took " << faults << " page faults: the heap is on 4 KB pages";
}

}  // namespace
}  // namespace mvs2
