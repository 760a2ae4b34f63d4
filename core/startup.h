// Process start-up shared by every executable of the project.
#pragma once

#include <cstddef>

namespace mvs2 {

// Keeps large allocations in the heap instead of fresh mmap()s, stops glibc from returning freed memory to
// the system, makes every thread allocate from that one heap, and puts the heap on transparent huge pages
// (ReserveHeapOnHugePages). In this VM (and many others) touching freshly mapped pages is very slow, and glibc
// maps every block above its mmap threshold anew: with the defaults a 3D convolution over a cost volume runs
// 5-25x slower, because each forward pass allocates, faults in and unmaps hundreds of MB. With mmap disabled
// the blocks come from the heap, stay resident and are reused. Call first thing in main(). Returns true when
// every setting was accepted.
bool KeepLargeAllocationsInHeap();

// Grows the heap once by half of the RAM (at most 16 GB) of address space, untouched, and asks the kernel
// for transparent huge pages on it (madvise, which the default THP mode "madvise" honours): the next heap
// allocations are faulted in 2 MB at a time instead of 4 KB. Every first touch of a 4 KB page is a page
// fault, about 15 us each in this project's VM (4 ms per MB, measured; a 2 MB page costs 0.07-1.9 ms per
// MB), so a fusion of 16 views at 640x480 spent a fifth of its CPU time in 23k faults; on bare metal huge
// pages still save the faults and TLB misses. glibc's own switch for this (GLIBC_TUNABLES=
// glibc.malloc.hugetlb=1) is read from the environment only. Nothing is touched, so the resident memory does
// not grow; beyond the reservation the heap grows on small pages as before. Returns the bytes advised (0 under
// strict overcommit, where reserved address space counts against the system's commit limit, or when the
// system refused).
size_t ReserveHeapOnHugePages();

// The size of a transparent huge page on x86-64 and arm64 (4 KB base pages).
constexpr size_t kHugePage = size_t{2} << 20;

// Asks for transparent huge pages on the 2 MB-aligned part of [data, data + bytes) (memory not yet touched).
// Best effort; returns the bytes advised (0 when the range holds no whole huge page or the kernel refused).
size_t AdviseHugePages(const void* data, size_t bytes);

// True in builds with AddressSanitizer (scripts/sanitize.sh, scripts/fuzz.sh): its allocator replaces glibc's,
// so the mallopt() settings above do not apply, and reserving the heap would only make it map and poison
// the shadow of GBs in every process (10 s per test).
#if defined(__SANITIZE_ADDRESS__)
constexpr bool kSanitizerAllocator = true;
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
constexpr bool kSanitizerAllocator = true;
#else
constexpr bool kSanitizerAllocator = false;
#endif
#else
constexpr bool kSanitizerAllocator = false;
#endif

// KeepLargeAllocationsInHeap() (not under kSanitizerAllocator) and anything else every executable needs at
// start-up.
void InitProcess();

}  // namespace mvs2
