#include "fusion/huge_pages.h"

#include <sys/mman.h>

#include <algorithm>
#include <cstdlib>

#include "core/error.h"

namespace mvs2 {
namespace fusion {
namespace {

size_t RoundUp(size_t bytes, size_t unit) { return (bytes + unit - 1) / unit * unit; }

}  // namespace

ZeroedBlock::ZeroedBlock(size_t bytes) : size_(bytes) {
  if (bytes == 0) return;
  if (bytes >= kHugePage) {
    const size_t mapped = RoundUp(bytes, kHugePage);
    // One huge page more than needed, so that a 2 MB-aligned start can be cut out of it.
    void* raw = ::mmap(nullptr, mapped + kHugePage, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
    if (raw != MAP_FAILED) {
      const uintptr_t start = reinterpret_cast<uintptr_t>(raw);
      const uintptr_t aligned = RoundUp(start, kHugePage);
      if (aligned > start) ::munmap(raw, aligned - start);
      const uintptr_t end = aligned + mapped;
      if (start + mapped + kHugePage > end) ::munmap(reinterpret_cast<void*>(end), start + mapped + kHugePage - end);
      data_ = reinterpret_cast<void*>(aligned);
      mapped_ = mapped;
      AdviseHugePages(data_, mapped_);  // best effort: without THP, ordinary pages
      return;
    }
  }
  data_ = std::calloc(bytes, 1);
  MVS2_CHECK(data_ != nullptr, "fusion: out of memory allocating " << bytes << " bytes");
}

ZeroedBlock& ZeroedBlock::operator=(ZeroedBlock&& other) noexcept {
  if (this != &other) {
    Release();
    data_ = other.data_;
    size_ = other.size_;
    mapped_ = other.mapped_;
    other.data_ = nullptr;
    other.size_ = other.mapped_ = 0;
  }
  return *this;
}

ZeroedBlock::~ZeroedBlock() { Release(); }

void ZeroedBlock::Release() {
  if (data_ == nullptr) return;
  if (mapped_ > 0) {
    ::munmap(data_, mapped_);
  } else {
    std::free(data_);
  }
  data_ = nullptr;
}

uint8_t* ZeroedArena::Allocate(size_t bytes) {
  if (blocks_.empty() || used_ + bytes > blocks_.back().capacity()) {
    blocks_.emplace_back(std::max(bytes, kHugePage));
    used_ = 0;
  }
  uint8_t* p = static_cast<uint8_t*>(blocks_.back().data()) + used_;
  used_ += bytes;
  return p;
}

size_t ZeroedArena::BytesReserved() const {
  size_t total = 0;
  for (const ZeroedBlock& block : blocks_) total += block.capacity();
  return total;
}

}  // namespace fusion
}  // namespace mvs2
