#include "colmap_plugin/dense_io.h"

#include <sys/resource.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "core/error.h"
#include "core/file_io.h"
#include "tests/test_util.h"

namespace fs = std::filesystem;

namespace mvs2 {
namespace colmap {
namespace {

using ::testing::AllOf;
using ::testing::HasSubstr;
using ::testing::ThrowsMessage;

void WriteBytes(const std::string& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

TEST(DenseIoTest, DepthAndNormalMapRoundTripAndLayout) {
  test::TempDir dir;
  DepthMap depth(7, 5);
  NormalMap normal(7, 5);
  for (int r = 0; r < 5; ++r) {
    for (int c = 0; c < 7; ++c) {
      depth.at(r, c) = (r + c) % 4 == 0 ? 0.0f : static_cast<float>(test::Uniform(0.5, 3.0));
      normal.set_normal(r, c, Eigen::Vector3f(static_cast<float>(test::Uniform(-1, 1)),
                                              static_cast<float>(test::Uniform(-1, 1)), -1.0f)
                                  .normalized());
    }
  }
  WriteDepthMap(dir / "d.bin", depth);
  WriteNormalMap(dir / "n.bin", normal);
  const DepthMap depth_back = ReadDepthMap(dir / "d.bin");
  const NormalMap normal_back = ReadNormalMap(dir / "n.bin");
  EXPECT_EQ(depth_back.width(), 7);
  EXPECT_EQ(depth_back.height(), 5);
  EXPECT_EQ(depth_back.data(), depth.data());
  EXPECT_EQ(normal_back.data(), normal.data());
  // The bytes COLMAP's Mat<float>::Write produces: "W&H&C&" then planar float32.
  const std::string bytes = ReadFile(dir / "n.bin");
  ASSERT_EQ(bytes.substr(0, 6), "7&5&3&");
  ASSERT_EQ(bytes.size(), 6 + 7 * 5 * 3 * 4u);
  float value;
  std::memcpy(&value, bytes.data() + 6 + 4 * (2 * 7 * 5 + 3 * 7 + 4), 4);  // channel 2, row 3, col 4
  EXPECT_EQ(value, normal.at(3, 4, 2));
}

TEST(DenseIoTest, BadMapFilesNameTheProblem) {
  test::TempDir dir;
  DepthMap depth(4, 3, 1.5f);
  WriteDepthMap(dir / "d.bin", depth);
  const std::string bytes = ReadFile(dir / "d.bin");
  WriteBytes(dir / "t.bin", bytes.substr(0, bytes.size() - 2));
  EXPECT_THAT([&] { ReadDepthMap(dir / "t.bin"); },
              ThrowsMessage<Error>(AllOf(HasSubstr("t.bin"), HasSubstr("truncated"), HasSubstr("4x3x1"))));
  WriteBytes(dir / "long.bin", bytes + "xxxx");
  EXPECT_THAT([&] { ReadDepthMap(dir / "long.bin"); }, ThrowsMessage<Error>(HasSubstr("but the file has 58")));
  EXPECT_THAT([&] { ReadNormalMap(dir / "d.bin"); },
              ThrowsMessage<Error>(AllOf(HasSubstr("d.bin"), HasSubstr("header says 1"))));
  // A header that claims more than the file holds is refused before anything is allocated (issue 17): a 30-byte
  // file claiming 1048576 x 1048576 ended in std::bad_alloc naming no file, one claiming 65536 x 65536 made the
  // reader allocate and zero 16 GB.
  WriteBytes(dir / "huge.bin", std::string("1048576&1048576&1&") + std::string(12, '\0'));
  EXPECT_THAT([&] { ReadDepthMap(dir / "huge.bin"); },
              ThrowsMessage<Error>(AllOf(HasSubstr("huge.bin"), HasSubstr("truncated"), HasSubstr("1048576x1048576x1"))));
  WriteBytes(dir / "big.bin", std::string("65536&65536&1&") + std::string(16, '\0'));
  rusage before{}, after{};
  getrusage(RUSAGE_SELF, &before);
  EXPECT_THAT([&] { ReadDepthMap(dir / "big.bin"); },
              ThrowsMessage<Error>(AllOf(HasSubstr("big.bin"), HasSubstr("needs 17179869198 bytes"))));
  getrusage(RUSAGE_SELF, &after);
  EXPECT_LT(after.ru_maxrss - before.ru_maxrss, 64 * 1024) << "KB of peak memory for a 30-byte map";
  WriteBytes(dir / "h.bin", "4&x&1&" + bytes.substr(6));
  EXPECT_THAT([&] { ReadDepthMap(dir / "h.bin"); }, ThrowsMessage<Error>(HasSubstr("height field")));
  std::string nan_bytes = bytes;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  std::memcpy(nan_bytes.data() + 6 + 4 * (1 * 4 + 2), &nan, 4);
  WriteBytes(dir / "nan.bin", nan_bytes);
  EXPECT_THAT([&] { ReadDepthMap(dir / "nan.bin"); },
              ThrowsMessage<Error>(AllOf(HasSubstr("row 1, col 2"), HasSubstr("nan"))));
  EXPECT_THAT([&] { ReadDepthMap(dir / "absent.bin"); }, ThrowsMessage<Error>(HasSubstr("absent.bin")));
}

TEST(DenseIoTest, PatchMatchConfigRoundTrip) {
  test::TempDir dir;
  std::vector<PatchMatchEntry> entries(3);
  entries[0].ref_image = "a.png";
  entries[0].src_images = {"b.png", "sub/c.png"};
  entries[1].ref_image = "b.png";
  entries[1].kind = PatchMatchEntry::Kind::kAuto;
  entries[1].auto_count = 20;
  entries[2].ref_image = "sub/c.png";
  entries[2].kind = PatchMatchEntry::Kind::kAll;
  WritePatchMatchConfig(dir / "patch-match.cfg", entries);
  EXPECT_EQ(ReadFile(dir / "patch-match.cfg"), "a.png\nb.png, sub/c.png\nb.png\n__auto__, 20\nsub/c.png\n__all__\n");
  const std::vector<PatchMatchEntry> back = ReadPatchMatchConfig(dir / "patch-match.cfg");
  ASSERT_EQ(back.size(), 3u);
  for (size_t i = 0; i < 3; ++i) {
    EXPECT_EQ(back[i].ref_image, entries[i].ref_image);
    EXPECT_EQ(back[i].kind, entries[i].kind);
    EXPECT_EQ(back[i].auto_count, entries[i].auto_count);
    EXPECT_EQ(back[i].src_images, entries[i].src_images);
  }
  // What a user may type: spaces, blank lines, no spaces after commas.
  WriteTextFileAtomic(dir / "user.cfg", "\n  a.png \n b.png,c.png\n\nc.png\n__auto__,3\n");
  const std::vector<PatchMatchEntry> user = ReadPatchMatchConfig(dir / "user.cfg");
  ASSERT_EQ(user.size(), 2u);
  EXPECT_EQ(user[0].src_images, (std::vector<std::string>{"b.png", "c.png"}));
  EXPECT_EQ(user[1].auto_count, 3);
  WriteTextFileAtomic(dir / "odd.cfg", "a.png\nb.png\nc.png\n");
  EXPECT_THAT([&] { ReadPatchMatchConfig(dir / "odd.cfg"); },
              ThrowsMessage<Error>(AllOf(HasSubstr("odd.cfg"), HasSubstr("'c.png' has no line"))));
  WriteTextFileAtomic(dir / "auto.cfg", "a.png\n__auto__, x\n");
  EXPECT_THAT([&] { ReadPatchMatchConfig(dir / "auto.cfg"); }, ThrowsMessage<Error>(HasSubstr("'x'")));
}

TEST(DenseIoTest, FusionConfigRoundTrip) {
  test::TempDir dir;
  const std::vector<std::string> names = {"a.png", "sub/b.jpg", "c.png"};
  WriteFusionConfig(dir / "fusion.cfg", names);
  EXPECT_EQ(ReadFile(dir / "fusion.cfg"), "a.png\nsub/b.jpg\nc.png\n");
  EXPECT_EQ(ReadFusionConfig(dir / "fusion.cfg"), names);
}

TEST(DenseIoTest, FusedPlyRoundTripAndHeader) {
  test::TempDir dir;
  std::vector<FusedPoint> points(50);
  for (size_t i = 0; i < points.size(); ++i) {
    points[i].xyz = Eigen::Vector3f::Random();
    points[i].normal = Eigen::Vector3f::Random().normalized();
    points[i].rgb = Eigen::Matrix<uint8_t, 3, 1>(static_cast<uint8_t>(i), static_cast<uint8_t>(2 * i), 7);
    for (size_t k = 0; k < i % 4; ++k) points[i].visibility.push_back(static_cast<uint32_t>(i + k));
  }
  const std::string path = dir / "fused.ply";
  WriteFusedPly(path, points);
  const std::string bytes = ReadFile(path);
  const std::string header =
      "ply\nformat binary_little_endian 1.0\nelement vertex 50\nproperty float x\nproperty float y\n"
      "property float z\nproperty float nx\nproperty float ny\nproperty float nz\nproperty uchar red\n"
      "property uchar green\nproperty uchar blue\nend_header\n";
  EXPECT_EQ(bytes.substr(0, header.size()), header);
  EXPECT_EQ(bytes.size(), header.size() + 50 * 27u);
  const std::vector<FusedPoint> back = ReadFusedPly(path);
  ASSERT_EQ(back.size(), points.size());
  for (size_t i = 0; i < points.size(); ++i) {
    EXPECT_EQ(back[i].xyz, points[i].xyz);
    EXPECT_EQ(back[i].normal, points[i].normal);
    EXPECT_EQ(back[i].rgb, points[i].rgb);
    EXPECT_EQ(back[i].visibility, points[i].visibility);
  }
  const std::string vis = ReadFile(path + ".vis");
  uint64_t count;
  std::memcpy(&count, vis.data(), 8);
  EXPECT_EQ(count, 50u);
  // A .vis for another cloud, or a truncated cloud, is an error.
  std::string bad_vis = vis;
  count = 49;
  std::memcpy(bad_vis.data(), &count, 8);
  WriteBytes(path + ".vis", bad_vis);
  EXPECT_THAT([&] { ReadFusedPly(path); }, ThrowsMessage<Error>(AllOf(HasSubstr("fused.ply.vis"), HasSubstr("49"))));
  fs::remove(path + ".vis");
  EXPECT_TRUE(ReadFusedPly(path)[3].visibility.empty());
  WriteBytes(path, bytes.substr(0, bytes.size() - 5));
  EXPECT_THAT([&] { ReadFusedPly(path); }, ThrowsMessage<Error>(AllOf(HasSubstr("fused.ply"), HasSubstr("truncated"))));
  // A vertex count whose product with the record size wraps around to the body's size (2^61 + 1 records of 24
  // bytes "need" 24 bytes modulo 2^64) is refused before the points are allocated (issue 17).
  const float one[6] = {1, 2, 3, 0, 0, 1};
  WriteBytes(path, "ply\nformat binary_little_endian 1.0\nelement vertex 2305843009213693953\nproperty float x\n"
                   "property float y\nproperty float z\nproperty float nx\nproperty float ny\nproperty float nz\n"
                   "end_header\n" + std::string(reinterpret_cast<const char*>(one), sizeof(one)));
  EXPECT_THAT([&] { ReadFusedPly(path); },
              ThrowsMessage<Error>(AllOf(HasSubstr("fused.ply"), HasSubstr("2305843009213693953 vertices"))));
}

TEST(DenseIoTest, ImagesListReadWrite) {
  test::TempDir dir;
  RgbImage image(5, 4);
  for (int i = 0; i < 5 * 4 * 3; ++i) image.data()[i] = static_cast<uint8_t>(i * 4);
  for (int k = 0; k < 3; ++k) image.at(0, 1, k) = 0;
  CreateDirectories(dir / "images/sub");
  WriteImage(dir / "images/b.png", image);
  WriteImage(dir / "images/sub/a.JPG", image);
  WriteImage(dir / "images/c.jpg", image);
  WriteTextFileAtomic(dir / "images/notes.txt", "not an image");
  WriteTextFileAtomic(dir / "images/.hidden.png", "hidden");
  EXPECT_EQ(ListImages(dir / "images"), (std::vector<std::string>{"b.png", "c.jpg", "sub/a.JPG"}));
  const RgbImage back = ReadImage(dir / "images/b.png");
  EXPECT_EQ(back.width(), 5);
  EXPECT_EQ(back.height(), 4);
  EXPECT_EQ(back.data(), image.data());  // PNG is lossless and channel order survives
  EXPECT_EQ(back.at(3, 2, 1), image.at(3, 2, 1));
  EXPECT_EQ(ReadImage(dir / "images/c.jpg").width(), 5);
  const Mask mask = ReadMask(dir / "images/b.png");
  EXPECT_EQ(mask.width(), 5);
  EXPECT_GT(mask.at(3, 4), 0);
  EXPECT_EQ(mask.at(0, 1), 0);  // a black pixel is excluded
  EXPECT_THAT([&] { ReadImage(dir / "images/notes.txt"); }, ThrowsMessage<Error>(HasSubstr("cannot decode")));
  EXPECT_THAT([&] { ReadImage(dir / "images/none.png"); }, ThrowsMessage<Error>(HasSubstr("does not exist")));
  EXPECT_THAT([&] { ListImages(dir / "nothing"); }, ThrowsMessage<Error>(HasSubstr("does not exist")));
}

TEST(DenseIoTest, MapPathMatchesColmapLayout) {
  EXPECT_EQ(MapPath("/w", "sub/a.png", MapKind::kDepth), "/w/stereo/depth_maps/sub/a.png.geometric.bin");
  EXPECT_EQ(MapPath("/w", "a.jpg", MapKind::kNormal, "photometric"), "/w/stereo/normal_maps/a.jpg.photometric.bin");
  EXPECT_THROW(MapPath("/w", "a.jpg", MapKind::kNormal, "other"), Error);
}

}  // namespace
}  // namespace colmap
}  // namespace mvs2
