// Process start-up shared by every executable of the project.
#pragma once

namespace mvs2 {

// Keeps large allocations in the heap instead of fresh mmap()s, and stops glibc from returning freed memory
// to the system. In this VM (and many others) touching freshly mapped pages is very slow, and glibc maps every
// block above its mmap threshold anew: with the defaults a 3D convolution over a cost volume runs 5-25x
// slower, because each forward pass allocates, faults in and unmaps hundreds of MB. With mmap disabled the
// blocks come from the heap, stay resident and are reused. Call first thing in main(). Returns true when
// every setting was accepted.
bool KeepLargeAllocationsInHeap();

// KeepLargeAllocationsInHeap() and anything else every executable needs at start-up.
void InitProcess();

}  // namespace mvs2
