// LibTorch's large CPU blocks from a region of their own (torch-free header).
//
// core/startup.h keeps every allocation in one never-trimmed glibc heap, so that the cost volumes of the next
// forward pass reuse pages that are already resident. In that heap the volumes (hundreds of MB each at
// 1600x1200) share the address space with everything small that outlives a view: cached features, maps,
// strings. One such block left inside the hole of a freed volume splits it, the next view's volume does not
// fit in either part, and the heap grows by a volume: at 1600x1200 the second view's forward pass added up to
// 1 GB resident over the first's, from run to run differently (docs/BENCHMARKS.md, "Quality"). Here the blocks
// of kLargeBlockBytes and more come from a reserved region that holds nothing else, best fit, freed ranges
// merged with their neighbours and kept resident: a forward pass allocates the same sequence of large blocks
// for every view of a size, into the same free ranges, so the region stops growing after the first view.
#pragma once

#include <cstddef>

namespace mvs2 {
namespace network {

// The smallest block the region serves: the 1/4-scale cost volumes of a 640x480 view (59-66 MB at 96 planes)
// and larger. Smaller blocks (most of the features, the maps) stay in the heap.
constexpr size_t kLargeBlockBytes = size_t{32} << 20;

// Makes LibTorch's CPU allocator serve blocks of kLargeBlockBytes and more from the region, once per process
// (later calls return the first's result). The region is address space only (MAP_NORESERVE, never touched
// here), as large as the RAM, on transparent huge pages where the kernel allows it. Not installed under the
// sanitizers' allocator, under strict overcommit (the reservation would count against the commit limit) or
// where the system refuses the address space: LibTorch's own allocator stays. Returns whether it is installed.
bool UseLargeBlockAllocator();

struct LargeBlockStats {
  size_t reserved = 0;    // bytes of address space
  size_t high_water = 0;  // bytes from the region's start to the end of the highest block ever served
  size_t in_use = 0;      // bytes served and not yet freed
  size_t blocks = 0;      // blocks served so far
  size_t fallbacks = 0;   // large blocks that did not fit in the region (served by LibTorch's allocator)
};

// Zero while the allocator is not installed.
LargeBlockStats GetLargeBlockStats();

}  // namespace network
}  // namespace mvs2
