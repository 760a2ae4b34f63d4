#include "core/startup.h"

#include <malloc.h>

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
  return ok;
}

void InitProcess() {
  if (!KeepLargeAllocationsInHeap()) {
    std::cerr << "warning: could not tune malloc; large allocations may be slow" << std::endl;
  }
}

}  // namespace mvs2
