#include "core/startup.h"

#include <malloc.h>
#include <sys/mman.h>
#include <unistd.h>

#include <algorithm>
#include <cstdint>
#include <cstdlib>
#include <fstream>
#include <iostream>

namespace mvs2 {

bool KeepLargeAllocationsInHeap() {
  bool ok = true;
  // No block is ever served by mmap(); glibc falls back to the main heap (sbrk) for large requests.
  ok &= mallopt(M_MMAP_MAX, 0) == 1;
  // Never shrink the heap after frees (-1 disables trimming completely, man mallopt): the next forward pass
  // reuses the same pages. A finite threshold is not enough: once the working set exceeds it, glibc hands the
  // heap back after every pass and the next one faults it in again (300k+ page faults per view at D = 192).
  ok &= mallopt(M_TRIM_THRESHOLD, -1) == 1;
  // Grow the heap in generous steps so large tensors do not cost one brk() each.
  ok &= mallopt(M_TOP_PAD, 64 << 20) == 1;
  // One heap for every thread (glibc's per-thread arenas are separate mappings that the advice below would
  // not cover). The hot loops of the project do not allocate, and small blocks still come from the per-thread
  // caches without a lock.
  ok &= mallopt(M_ARENA_MAX, 1) == 1;
  ReserveHeapOnHugePages();
  return ok;
}

size_t AdviseHugePages(const void* data, size_t bytes) {
  const uintptr_t begin = (reinterpret_cast<uintptr_t>(data) + kHugePage - 1) & ~uintptr_t{kHugePage - 1};
  const uintptr_t end = (reinterpret_cast<uintptr_t>(data) + bytes) & ~uintptr_t{kHugePage - 1};
  if (end <= begin || ::madvise(reinterpret_cast<void*>(begin), end - begin, MADV_HUGEPAGE) != 0) return 0;
  return end - begin;
}

size_t ReserveHeapOnHugePages() {
  // Under strict overcommit (mode 2) untouched address space still counts against the system's commit limit:
  // reserving it there would take memory from other processes, so the heap stays as it is.
  std::ifstream overcommit("/proc/sys/vm/overcommit_memory");
  int overcommit_mode = 0;
  if (overcommit >> overcommit_mode && overcommit_mode == 2) return 0;
  const long pages = sysconf(_SC_PHYS_PAGES), page_size = sysconf(_SC_PAGESIZE);
  if (pages <= 0 || page_size <= 0) return 0;
  // Half of the RAM, at most 16 GB: address space only, never touched here. Less is not enough: a 1600x1200
  // forward pass peaks at 4.5 GB, and with 4 GB reserved the part beyond was faulted in again on every pass
  // (12k faults per view).
  const size_t bytes = std::min<size_t>(static_cast<size_t>(pages) * page_size / 2, size_t{16} << 30);
  // With mmap disabled (above) the block is carved from the heap by brk(); freeing it leaves the heap that
  // large, as trimming is off, and the next allocations are served from the advised range.
  void* block = std::malloc(bytes);
  if (block == nullptr) return 0;  // the system refused the address space: the heap stays on small pages
  const size_t advised = AdviseHugePages(block, bytes);
  std::free(block);
  return advised;
}

void InitProcess() {
  if (kSanitizerAllocator) return;
  if (!KeepLargeAllocationsInHeap()) {
    std::cerr << "warning: could not tune malloc; large allocations may be slow" << std::endl;
  }
}

}  // namespace mvs2
