// Large plain arrays of the fusion on transparent huge pages, and an arena for many small ones.
//
// The fusion writes ~20 bytes per pixel of every loaded view into memory it has just allocated, and the time
// goes into first touches: every fresh 4 KB page is one page fault. In VMs a fault is expensive (about 15 us
// per 4 KB page on this project's VM, 4 ms per MB, against 0.07-1.9 ms per MB on 2 MB pages, which the kernel
// hands out on request in its default "madvise" THP mode); on bare metal it still costs a kernel entry per page.
// glibc's allocator returns memory that is never on huge pages (its heap is not advised) and, with the
// project's start-up settings (core/startup.h: no mmap, no trimming), fragments it so that the next view's
// buffers land on fresh pages again. The arrays here are therefore mapped directly, 2 MB-aligned and rounded up
// to whole huge pages, and given back to the kernel when freed, so that the next one reuses the same pages.
//
// Internal to fusion/ (no COLMAP, no torch).
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <type_traits>
#include <vector>

#include "core/startup.h"

namespace mvs2 {
namespace fusion {

// kHugePage and AdviseHugePages(data, bytes) come from core/startup.h; this adds the vector form.
using mvs2::AdviseHugePages;

template <typename T>
void AdviseHugePages(const std::vector<T>& v) {
  AdviseHugePages(v.data(), v.capacity() * sizeof(T));
}

// `bytes` of zeroed memory. From `kHugePage` bytes on it is its own mapping, 2 MB-aligned, rounded up to whole
// huge pages (at most 2 MB, under half, more than asked; pages never touched cost nothing) and advised for huge
// pages; smaller blocks come from calloc. Without THP this is an ordinary allocation.
class ZeroedBlock {
 public:
  ZeroedBlock() = default;
  explicit ZeroedBlock(size_t bytes);
  ~ZeroedBlock();
  ZeroedBlock(ZeroedBlock&& other) noexcept { *this = std::move(other); }
  ZeroedBlock& operator=(ZeroedBlock&& other) noexcept;
  ZeroedBlock(const ZeroedBlock&) = delete;
  ZeroedBlock& operator=(const ZeroedBlock&) = delete;

  void* data() const { return data_; }
  size_t size() const { return size_; }      // as asked
  size_t capacity() const { return mapped_ > 0 ? mapped_ : size_; }  // usable bytes

 private:
  void Release();
  void* data_ = nullptr;
  size_t size_ = 0;
  size_t mapped_ = 0;  // bytes of the mapping; 0 = from calloc
};

// A fixed-size array of plain values whose all-zero bytes are a valid value (the arrays start that way).
template <typename T>
class ZeroedArray {
  static_assert(std::is_trivially_copyable_v<T>, "ZeroedArray holds plain values");

 public:
  ZeroedArray() = default;
  explicit ZeroedArray(size_t n) : block_(n * sizeof(T)), size_(n) {}
  size_t size() const { return size_; }
  bool empty() const { return size_ == 0; }
  T* data() { return static_cast<T*>(block_.data()); }
  const T* data() const { return static_cast<const T*>(block_.data()); }
  T& operator[](size_t i) { return data()[i]; }
  const T& operator[](size_t i) const { return data()[i]; }

 private:
  ZeroedBlock block_;
  size_t size_ = 0;
};

// Zeroed byte ranges carved one after another out of huge-page blocks, all freed with the arena: for many
// arrays that are each smaller than a huge page (one consumed-pixel mask per view), which would otherwise each
// take 4 KB pages. A range never straddles two blocks.
class ZeroedArena {
 public:
  // `bytes` zeroed bytes, valid until the arena is destroyed.
  uint8_t* Allocate(size_t bytes);
  size_t BytesReserved() const;  // sum of the blocks' capacities

 private:
  std::vector<ZeroedBlock> blocks_;
  size_t used_ = 0;  // of the last block
};

}  // namespace fusion
}  // namespace mvs2
