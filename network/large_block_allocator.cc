#include "network/large_block_allocator.h"

#include <sys/mman.h>
#include <unistd.h>

#include <cstdint>
#include <cstring>
#include <fstream>
#include <iterator>
#include <map>
#include <mutex>
#include <unordered_map>

#include <c10/core/Allocator.h>
#include <c10/core/CPUAllocator.h>

#include "core/startup.h"

namespace mvs2 {
namespace network {
namespace {

// Best fit over the free ranges of one reserved region, in multiples of huge pages; freed ranges are merged
// with free neighbours. Few blocks are alive at once (the volumes of one forward pass), so a map suffices.
class Region {
 public:
  Region(char* base, size_t size) : base_(base), size_(size) { free_[0] = size; }

  // nullptr when no free range is large enough.
  void* Allocate(size_t bytes) {
    const size_t size = (bytes + kHugePage - 1) / kHugePage * kHugePage;
    std::lock_guard<std::mutex> lock(mutex_);
    auto best = free_.end();
    for (auto it = free_.begin(); it != free_.end(); ++it) {
      if (it->second >= size && (best == free_.end() || it->second < best->second)) best = it;
    }
    if (best == free_.end()) {
      ++stats_.fallbacks;
      return nullptr;
    }
    const size_t offset = best->first, remaining = best->second - size;
    free_.erase(best);
    if (remaining > 0) free_[offset + size] = remaining;
    used_[offset] = size;
    stats_.in_use += size;
    stats_.high_water = std::max(stats_.high_water, offset + size);
    ++stats_.blocks;
    return base_ + offset;
  }

  bool Contains(const void* p) const {
    const char* c = static_cast<const char*>(p);
    return c >= base_ && c < base_ + size_;
  }

  void Free(void* p) {
    const size_t offset = static_cast<size_t>(static_cast<char*>(p) - base_);
    std::lock_guard<std::mutex> lock(mutex_);
    const auto used = used_.find(offset);
    if (used == used_.end()) return;  // not a block of the region: nothing to do (never happens)
    size_t begin = offset, size = used->second;
    used_.erase(used);
    stats_.in_use -= size;
    auto next = free_.lower_bound(begin);
    if (next != free_.end() && next->first == begin + size) {
      size += next->second;
      next = free_.erase(next);
    }
    if (next != free_.begin()) {
      const auto previous = std::prev(next);
      if (previous->first + previous->second == begin) {
        begin = previous->first;
        size += previous->second;
        free_.erase(previous);
      }
    }
    free_[begin] = size;
  }

  LargeBlockStats stats() const {
    std::lock_guard<std::mutex> lock(mutex_);
    LargeBlockStats s = stats_;
    s.reserved = size_;
    return s;
  }

 private:
  char* const base_;
  const size_t size_;
  mutable std::mutex mutex_;
  std::map<size_t, size_t> free_;             // offset -> bytes
  std::unordered_map<size_t, size_t> used_;   // offset -> bytes
  LargeBlockStats stats_;
};

class LargeBlockAllocator final : public c10::Allocator {
 public:
  LargeBlockAllocator(c10::Allocator* fallback, Region* region) : fallback_(fallback), region_(region) {
    instance_ = this;
  }

  // Both signatures: LibTorch 1.x overrides the const one, 2.3 and later made it non-const. No `override` on
  // any of them, as neither version has them all (clang warns when some overrides say it and others do not).
  c10::DataPtr allocate(size_t bytes) const { return Allocate(bytes); }
  c10::DataPtr allocate(size_t bytes) { return Allocate(bytes); }
  // Pure virtual since LibTorch 2.3; an unused extra before.
  void copy_data(void* dest, const void* src, std::size_t count) const { std::memcpy(dest, src, count); }

  c10::DeleterFnPtr raw_deleter() const {
    return fallback_->raw_deleter() != nullptr ? &DeleteRaw : nullptr;
  }

  const Region& region() const { return *region_; }

 private:
  c10::DataPtr Allocate(size_t bytes) const {
    if (bytes >= kLargeBlockBytes) {
      if (void* p = region_->Allocate(bytes)) return c10::DataPtr(p, p, &DeleteLarge, c10::Device(c10::DeviceType::CPU));
    }
    return fallback_->allocate(bytes);
  }
  static void DeleteLarge(void* p) { instance_->region_->Free(p); }
  // raw_allocate()'s blocks: either the region's or the fallback's own raw ones.
  static void DeleteRaw(void* p) {
    if (instance_->region_->Contains(p)) {
      instance_->region_->Free(p);
    } else {
      instance_->fallback_->raw_deleter()(p);
    }
  }

  c10::Allocator* const fallback_;
  Region* const region_;
  static LargeBlockAllocator* instance_;
};

LargeBlockAllocator* LargeBlockAllocator::instance_ = nullptr;

// Never destroyed: tensors may be freed during static destruction at exit.
LargeBlockAllocator* g_allocator = nullptr;

LargeBlockAllocator* Install() {
  if (kSanitizerAllocator) return nullptr;
  std::ifstream overcommit("/proc/sys/vm/overcommit_memory");
  int overcommit_mode = 0;
  if (overcommit >> overcommit_mode && overcommit_mode == 2) return nullptr;
  const long pages = sysconf(_SC_PHYS_PAGES), page_size = sysconf(_SC_PAGESIZE);
  if (pages <= 0 || page_size <= 0) return nullptr;
  const size_t bytes = static_cast<size_t>(pages) * page_size / kHugePage * kHugePage;
  // One huge page more, to align the region's start to one.
  void* mapping = ::mmap(nullptr, bytes + kHugePage, PROT_READ | PROT_WRITE, MAP_PRIVATE | MAP_ANONYMOUS | MAP_NORESERVE,
                         -1, 0);
  if (mapping == MAP_FAILED) return nullptr;
  char* base = reinterpret_cast<char*>((reinterpret_cast<uintptr_t>(mapping) + kHugePage - 1) & ~uintptr_t{kHugePage - 1});
  AdviseHugePages(base, bytes);
  auto* region = new Region(base, bytes);
  auto* allocator = new LargeBlockAllocator(c10::GetCPUAllocator(), region);
  // Above the default CPU allocator's priority (0), so that nothing registered later at 0 replaces it.
  c10::SetCPUAllocator(allocator, /*priority=*/1);
  return allocator;
}

}  // namespace

bool UseLargeBlockAllocator() {
  static std::once_flag once;
  std::call_once(once, [] { g_allocator = Install(); });
  return g_allocator != nullptr;
}

LargeBlockStats GetLargeBlockStats() { return g_allocator == nullptr ? LargeBlockStats() : g_allocator->region().stats(); }

}  // namespace network
}  // namespace mvs2
