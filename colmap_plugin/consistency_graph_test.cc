#include "colmap_plugin/consistency_graph.h"

#include <cstring>
#include <fstream>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/error.h"
#include "core/file_io.h"
#include "tests/test_util.h"

namespace mvs2 {
namespace colmap {
namespace {

using ::testing::HasSubstr;
using ::testing::ThrowsMessage;

void WriteBytes(const std::string& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

// The bytes COLMAP 3.8's ConsistencyGraph::Write produces for these records: "W&H&1&" and the int32 values.
std::string ColmapBytes(int width, int height, const std::vector<int32_t>& values) {
  std::string bytes = std::to_string(width) + "&" + std::to_string(height) + "&1&";
  const size_t header = bytes.size();
  bytes.resize(header + values.size() * sizeof(int32_t));
  std::memcpy(&bytes[header], values.data(), values.size() * sizeof(int32_t));
  return bytes;
}

TEST(ConsistencyGraphTest, RoundTripAndColmapLayout) {
  test::TempDir dir;
  ConsistencyGraph graph(4, 3);
  graph.Add(0, 1, {5});
  graph.Add(0, 3, {2, 7});
  graph.Add(2, 0, {7, 2, 9});
  EXPECT_EQ(graph.NumPixels(), 3u);
  const std::string path = dir / "a.png.geometric.bin";
  WriteConsistencyGraph(path, graph);
  // col, row, n, images per record, rows then columns.
  EXPECT_EQ(ReadFile(path), ColmapBytes(4, 3, {1, 0, 1, 5, 3, 0, 2, 2, 7, 0, 2, 3, 7, 2, 9}));
  const ConsistencyGraph back = ReadConsistencyGraph(path);
  EXPECT_EQ(back.width(), 4);
  EXPECT_EQ(back.height(), 3);
  EXPECT_EQ(back.NumPixels(), 3u);
  EXPECT_EQ(back.data(), graph.data());
  EXPECT_EQ(back.ImagesAt(0, 3), (std::vector<int>{2, 7}));
  EXPECT_EQ(back.ImagesAt(2, 0), (std::vector<int>{7, 2, 9}));
  EXPECT_TRUE(back.ImagesAt(1, 1).empty());
  // No pixel consistent with anything: the header alone.
  WriteConsistencyGraph(path, ConsistencyGraph(2, 2));
  EXPECT_EQ(ReadFile(path), "2&2&1&");
  EXPECT_EQ(ReadConsistencyGraph(path).NumPixels(), 0u);
}

TEST(ConsistencyGraphTest, RecordsComeInPixelOrderWithImages) {
  ConsistencyGraph graph(4, 3);
  graph.Add(1, 2, {0});
  EXPECT_THROW(graph.Add(1, 2, {1}), Error);  // twice
  EXPECT_THROW(graph.Add(0, 3, {1}), Error);  // before the last one
  EXPECT_THROW(graph.Add(2, 4, {1}), Error);  // outside
  EXPECT_THROW(graph.Add(2, 0, {}), Error);
  EXPECT_THROW(graph.Add(2, 0, {-1}), Error);
}

TEST(ConsistencyGraphTest, ReaderNamesTheFileAndTheBadRecord) {
  test::TempDir dir;
  const std::string path = dir / "g.bin";
  // COLMAP's reader skips records with no image: so does ours.
  WriteBytes(path, ColmapBytes(3, 2, {0, 0, 0, 2, 1, 1, 4}));
  const ConsistencyGraph tolerated = ReadConsistencyGraph(path);
  EXPECT_EQ(tolerated.NumPixels(), 1u);
  EXPECT_EQ(tolerated.ImagesAt(1, 2), (std::vector<int>{4}));
  EXPECT_TRUE(tolerated.ImagesAt(0, 0).empty());

  WriteBytes(path, "3&2&");
  EXPECT_THAT([&] { ReadConsistencyGraph(path); }, ThrowsMessage<Error>(HasSubstr("g.bin: not a COLMAP consistency graph")));
  WriteBytes(path, ColmapBytes(3, 2, {0, 0, 1, 4}) + "xy");
  EXPECT_THAT([&] { ReadConsistencyGraph(path); }, ThrowsMessage<Error>(HasSubstr("not a whole number of int32")));
  WriteBytes(path, ColmapBytes(3, 2, {0, 0, 3, 4}));
  EXPECT_THAT([&] { ReadConsistencyGraph(path); }, ThrowsMessage<Error>(HasSubstr("claims 3 images, but 1 values follow")));
  WriteBytes(path, ColmapBytes(3, 2, {0, 0, 1, 4, 3, 1, 1, 0}));
  EXPECT_THAT([&] { ReadConsistencyGraph(path); },
              ThrowsMessage<Error>(HasSubstr("record at byte 16 after the header: pixel (row 1, col 3) is outside")));
  WriteBytes(path, ColmapBytes(3, 2, {0, 0, 1, -2}));
  EXPECT_THAT([&] { ReadConsistencyGraph(path); }, ThrowsMessage<Error>(HasSubstr("image index -2")));
  WriteBytes(path, ColmapBytes(3, 2, {0, 0}));
  EXPECT_THAT([&] { ReadConsistencyGraph(path); }, ThrowsMessage<Error>(HasSubstr("is cut off")));
  EXPECT_THROW(ReadConsistencyGraph(dir / "missing.bin"), Error);
}

}  // namespace
}  // namespace colmap
}  // namespace mvs2
