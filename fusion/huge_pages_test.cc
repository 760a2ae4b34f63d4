#include "fusion/huge_pages.h"

#include <cstdint>
#include <set>
#include <utility>

#include <gtest/gtest.h>

namespace mvs2 {
namespace fusion {
namespace {

bool AllZero(const void* data, size_t bytes) {
  const uint8_t* p = static_cast<const uint8_t*>(data);
  for (size_t i = 0; i < bytes; ++i)
    if (p[i] != 0) return false;
  return true;
}

TEST(ZeroedBlock, LargeBlocksAreHugePageAlignedAndRoundedUp) {
  const size_t bytes = 5 * kHugePage / 2;  // 5 MB
  ZeroedBlock block(bytes);
  ASSERT_NE(block.data(), nullptr);
  EXPECT_EQ(reinterpret_cast<uintptr_t>(block.data()) % kHugePage, 0u);
  EXPECT_EQ(block.size(), bytes);
  EXPECT_EQ(block.capacity(), 3 * kHugePage);
  EXPECT_TRUE(AllZero(block.data(), block.capacity()));
  static_cast<uint8_t*>(block.data())[block.capacity() - 1] = 7;  // the whole capacity is usable
}

TEST(ZeroedBlock, SmallBlocksAreZeroedAndExact) {
  ZeroedBlock block(1000);
  ASSERT_NE(block.data(), nullptr);
  EXPECT_EQ(block.capacity(), 1000u);
  EXPECT_TRUE(AllZero(block.data(), 1000));
  EXPECT_EQ(ZeroedBlock(0).data(), nullptr);
}

TEST(ZeroedBlock, MovesOwnership) {
  ZeroedBlock a(3 * kHugePage);
  void* data = a.data();
  ZeroedBlock b(std::move(a));
  EXPECT_EQ(b.data(), data);
  EXPECT_EQ(a.data(), nullptr);
  ZeroedBlock c(100);
  c = std::move(b);  // frees c's own block
  EXPECT_EQ(c.data(), data);
  EXPECT_EQ(c.capacity(), 3 * kHugePage);
}

TEST(ZeroedArray, StartsZeroAndHoldsValues) {
  struct Pixel {
    float depth;
    int16_t normal[3];
  };
  ZeroedArray<Pixel> pixels(1000000);
  ASSERT_EQ(pixels.size(), 1000000u);
  EXPECT_TRUE(AllZero(pixels.data(), pixels.size() * sizeof(Pixel)));
  pixels[999999].depth = 2.5f;
  EXPECT_EQ(pixels[999999].depth, 2.5f);
  EXPECT_TRUE(ZeroedArray<Pixel>().empty());
}

TEST(ZeroedArena, RangesAreDisjointZeroedAndNeverStraddleBlocks) {
  ZeroedArena arena;
  const size_t sizes[] = {300000, 300000, 1500000, 700000, 5 * kHugePage / 2, 10};
  std::set<std::pair<uintptr_t, uintptr_t>> ranges;
  for (size_t bytes : sizes) {
    uint8_t* p = arena.Allocate(bytes);
    ASSERT_NE(p, nullptr);
    EXPECT_TRUE(AllZero(p, bytes));
    for (size_t i = 0; i < bytes; ++i) p[i] = 1;  // no other range changes, or a later AllZero fails
    const uintptr_t begin = reinterpret_cast<uintptr_t>(p);
    for (const auto& [b, e] : ranges) EXPECT_TRUE(begin + bytes <= b || begin >= e) << "ranges overlap";
    ranges.insert({begin, begin + bytes});
  }
  // 300k and 300k share the first 2 MB block; 1.5M does not fit after them and starts a second, 700k a third;
  // the 5 MB range gets a block of its own, rounded up to 6 MB, and the 10 bytes fit after it.
  EXPECT_EQ(arena.BytesReserved(), 3 * kHugePage + 3 * kHugePage);
}

}  // namespace
}  // namespace fusion
}  // namespace mvs2
