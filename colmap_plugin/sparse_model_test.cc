#include "colmap_plugin/sparse_model.h"

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "colmap_plugin/testing.h"
#include "core/error.h"
#include "core/file_io.h"
#include "tests/test_util.h"

namespace fs = std::filesystem;

namespace mvs2 {
namespace colmap {
namespace {

using ::testing::AllOf;
using ::testing::HasSubstr;

void WriteBytes(const std::string& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

template <typename T>
void Patch(std::string* bytes, size_t offset, T value) {
  ASSERT_LE(offset + sizeof(T), bytes->size());
  std::memcpy(bytes->data() + offset, &value, sizeof(T));
}

// Runs ReadSparseModel and returns the error message; fails the test when nothing is thrown.
std::string ReadError(const std::string& path) {
  try {
    ReadSparseModel(path);
  } catch (const Error& e) {
    return e.what();
  }
  ADD_FAILURE() << "reading " << path << " did not throw";
  return "";
}

TEST(SparseModelTest, BinaryRoundTripEveryCameraModel) {
  const Reconstruction model = testing::MakeRandomModel(15, 60);
  test::TempDir dir;
  WriteSparseModel(model, dir.path(), ModelFormat::kBinary);
  const Reconstruction back = ReadSparseModel(dir.path());
  ASSERT_EQ(back.cameras.size(), 11u);
  testing::ExpectModelsNear(model, back, 0.0, "binary");
  // File order is kept: .vis indices depend on it.
  for (size_t i = 0; i < model.images.size(); ++i) EXPECT_EQ(model.images[i].image_id, back.images[i].image_id);
  for (const auto& [id, camera] : model.cameras) EXPECT_EQ(camera, back.cameras.at(id));
}

// Without 2D points: the same cameras, images and points, every image's 2D points counted but not kept, in
// either format; the track indices are still checked against the counts, and such a model is never written.
TEST(SparseModelTest, ReadWithoutPoints2DKeepsEverythingElse) {
  const Reconstruction model = testing::MakeRandomModel(15, 60);
  SparseModelReadOptions without;
  without.points2D = false;
  for (const ModelFormat format : {ModelFormat::kBinary, ModelFormat::kText}) {
    SCOPED_TRACE(format == ModelFormat::kBinary ? "binary" : "text");
    test::TempDir dir;
    WriteSparseModel(model, dir.path(), format);
    const Reconstruction full = ReadSparseModel(dir.path());
    const Reconstruction lean = ReadSparseModel(dir.path(), without);
    EXPECT_TRUE(full.has_points2D);
    ASSERT_FALSE(lean.has_points2D);
    EXPECT_EQ(lean.cameras, full.cameras);
    ASSERT_EQ(lean.images.size(), full.images.size());
    ASSERT_EQ(lean.num_points2D.size(), full.images.size());
    for (size_t i = 0; i < full.images.size(); ++i) {
      EXPECT_EQ(lean.images[i].image_id, full.images[i].image_id);
      EXPECT_EQ(lean.images[i].name, full.images[i].name);
      EXPECT_EQ(lean.images[i].pose.q, full.images[i].pose.q);
      EXPECT_EQ(lean.images[i].pose.t, full.images[i].pose.t);
      EXPECT_TRUE(lean.images[i].points2D.empty());
      EXPECT_EQ(lean.num_points2D[i], full.images[i].points2D.size());
    }
    ASSERT_EQ(lean.points3D.size(), full.points3D.size());
    for (size_t k = 0; k < full.points3D.size(); ++k) {
      EXPECT_EQ(lean.points3D[k].xyz, full.points3D[k].xyz);
      ASSERT_EQ(lean.points3D[k].track.size(), full.points3D[k].track.size());
      for (size_t t = 0; t < full.points3D[k].track.size(); ++t) {
        EXPECT_EQ(lean.points3D[k].track[t].image_id, full.points3D[k].track[t].image_id);
        EXPECT_EQ(lean.points3D[k].track[t].point2D_idx, full.points3D[k].track[t].point2D_idx);
      }
    }
    Reconstruction bad = lean;
    bad.points3D[0].track[0].point2D_idx = static_cast<uint32_t>(bad.num_points2D[bad.FindImage(bad.points3D[0].track[0].image_id)]);
    EXPECT_THAT([&] { bad.Check("x"); }, ::testing::ThrowsMessage<Error>(HasSubstr("is out of range for image")));
    EXPECT_THAT([&] { WriteSparseModel(lean, dir / "copy", format); },
                ::testing::ThrowsMessage<Error>(HasSubstr("read without its 2D points")));
  }
}

TEST(SparseModelTest, TextRoundTripEveryCameraModel) {
  const Reconstruction model = testing::MakeRandomModel(15, 60);
  test::TempDir dir;
  WriteSparseModel(model, dir.path(), ModelFormat::kText);
  EXPECT_FALSE(fs::exists(dir / "cameras.bin"));
  const Reconstruction back = ReadSparseModel(dir.path());
  // 17 significant digits: doubles come back bit for bit.
  testing::ExpectModelsNear(model, back, 0.0, "text");
  for (size_t i = 0; i < model.images.size(); ++i) EXPECT_EQ(model.images[i].image_id, back.images[i].image_id);
  // The image without 2D points has an empty second line, which must not swallow the next image.
  EXPECT_TRUE(back.images.back().points2D.empty());
}

TEST(SparseModelTest, PrefersBinaryAndResolvesSubfolderZero) {
  const Reconstruction model = testing::MakeRandomModel(4, 10);
  Reconstruction other = testing::MakeRandomModel(5, 12);
  test::TempDir dir;
  const std::string sub = dir / "sparse/0";
  WriteSparseModel(model, sub, ModelFormat::kBinary);
  WriteSparseModel(other, sub, ModelFormat::kText);
  EXPECT_EQ(ResolveSparseModelPath(dir / "sparse"), sub);
  EXPECT_EQ(ResolveSparseModelPath(sub), sub);
  EXPECT_EQ(ReadSparseModel(dir / "sparse").images.size(), 4u);
  // Without all three .bin files the text model is read.
  fs::remove(fs::path(sub) / "points3D.bin");
  EXPECT_EQ(ReadSparseModel(dir / "sparse").images.size(), 5u);
  fs::remove(fs::path(sub) / "images.txt");
  EXPECT_THAT(ReadError(dir / "sparse"), AllOf(HasSubstr("no sparse model"), HasSubstr("cameras.bin")));
  EXPECT_THAT(ReadError(dir / "missing"), HasSubstr("does not exist"));
}

TEST(SparseModelTest, ToViewSetKeepsFileOrder) {
  const Reconstruction model = testing::MakeRandomModel(6, 10);
  const ViewSet views = ToViewSet(model);
  ASSERT_EQ(views.size(), 6u);
  for (size_t i = 0; i < views.size(); ++i) {
    EXPECT_EQ(views[i].name, model.images[i].name);
    EXPECT_EQ(views[i].camera, model.cameras.at(model.images[i].camera_id));
    EXPECT_EQ(views[i].pose.t, model.images[i].pose.t);
  }
}

// One camera, one image with one 2D point, and one point seen by it: small enough to patch by offset.
class BadSparseModelTest : public ::testing::Test {
 protected:
  void SetUp() override {
    model_.cameras.emplace(7, Camera::Pinhole(640, 480, 500, 500, 320, 240));
    Image image;
    image.image_id = 3;
    image.name = "a.png";
    image.camera_id = 7;
    image.points2D.push_back({Eigen::Vector2d(10, 20), 42});
    Image image2 = image;
    image2.image_id = 4;
    image2.name = "b.png";
    model_.images = {image, image2};
    Point3D point;
    point.point3D_id = 42;
    point.xyz = Eigen::Vector3d(1, 2, 3);
    point.track = {{3, 0}, {4, 0}};
    model_.points3D = {point};
  }
  std::string Bin(const std::string& name) const { return dir_ / (name + ".bin"); }
  std::string Txt(const std::string& name) const { return dir_ / (name + ".txt"); }

  Reconstruction model_;
  test::TempDir dir_;
};

// Image names become paths: one that leaves the images folder is refused, in both formats, naming the file
// and the image.
TEST_F(BadSparseModelTest, ImageNamesMustStayInsideTheWorkspace) {
  for (const char* bad : {"../evil.png", "/etc/passwd", "sub/../../x.png", "a//b.png"}) {
    for (const ModelFormat format : {ModelFormat::kBinary, ModelFormat::kText}) {
      Reconstruction model = model_;
      model.images[1].name = bad;
      const std::string dir = dir_ / (std::string(format == ModelFormat::kBinary ? "bin" : "txt") + "_" +
                                      std::to_string(std::hash<std::string>()(bad)));
      WriteSparseModel(model, dir, format);
      EXPECT_THAT(ReadError(dir), AllOf(HasSubstr(format == ModelFormat::kBinary ? "images.bin" : "images.txt"),
                                        HasSubstr(std::string("'") + bad + "'"),
                                        HasSubstr("the image name is not a path inside the images folder")))
          << bad;
    }
  }
  // Sub-folders are fine.
  Reconstruction model = model_;
  model.images[1].name = "sub/dir/b.png";
  WriteSparseModel(model, dir_ / "subfolders", ModelFormat::kBinary);
  EXPECT_EQ(ReadSparseModel(dir_ / "subfolders").images[1].name, "sub/dir/b.png");
}

// A kill between the renames of WriteSparseModel leaves its journal; the next reader finishes the commit.
TEST_F(BadSparseModelTest, AnInterruptedModelWriteIsFinishedByTheNextRead) {
  const std::string dir = dir_ / "interrupted";
  WriteSparseModel(model_, dir, ModelFormat::kBinary);
  Reconstruction moved = model_;
  moved.points3D[0].xyz = Eigen::Vector3d(7, 8, 9);
  // What the commit leaves after renaming cameras.bin and images.bin but not points3D.bin yet.
  const std::string tmp = dir + "/.points3D.tmp-1-9.bin";
  WriteSparseModel(moved, dir_ / "moved", ModelFormat::kBinary);
  fs::copy_file(dir_ / "moved/points3D.bin", tmp);
  WriteBytes(ModelJournalPath(dir), dir + "/.cameras.tmp-1-7.bin\t" + dir + "/cameras.bin\n" + dir +
                                        "/.images.tmp-1-8.bin\t" + dir + "/images.bin\n" + tmp + "\t" + dir +
                                        "/points3D.bin\nend\n");
  EXPECT_EQ(ReadSparseModel(dir).points3D[0].xyz, Eigen::Vector3d(7, 8, 9));
  EXPECT_FALSE(fs::exists(ModelJournalPath(dir)));
  EXPECT_FALSE(fs::exists(tmp));
}

// cameras.bin offsets: count 0, camera_id 8, model_id 12, width 16, height 24, params 32.
TEST_F(BadSparseModelTest, BinaryUnknownCameraModelId) {
  WriteSparseModel(model_, dir_.path(), ModelFormat::kBinary);
  std::string bytes = ReadFile(Bin("cameras"));
  Patch<int32_t>(&bytes, 12, 11);
  WriteBytes(Bin("cameras"), bytes);
  EXPECT_THAT(ReadError(dir_.path()),
              AllOf(HasSubstr("cameras.bin"), HasSubstr("camera 7"), HasSubstr("unknown camera model id 11")));
  Patch<int32_t>(&bytes, 12, -1);
  WriteBytes(Bin("cameras"), bytes);
  EXPECT_THAT(ReadError(dir_.path()), HasSubstr("unknown camera model id -1"));
}

TEST_F(BadSparseModelTest, BinaryTruncatedFiles) {
  WriteSparseModel(model_, dir_.path(), ModelFormat::kBinary);
  for (const char* name : {"cameras", "images", "points3D"}) {
    SCOPED_TRACE(name);
    const std::string bytes = ReadFile(Bin(name));
    // Cut at several places: inside the count, inside a record, in the last field.
    for (size_t cut : {size_t(3), bytes.size() / 2, bytes.size() - 1}) {
      WriteBytes(Bin(name), bytes.substr(0, cut));
      EXPECT_THAT(ReadError(dir_.path()), AllOf(HasSubstr(std::string(name) + ".bin"), HasSubstr("truncated")))
          << "cut at " << cut;
      // Skipping the 2D points still finds the file short.
      SparseModelReadOptions without;
      without.points2D = false;
      EXPECT_THAT([&] { ReadSparseModel(dir_.path(), without); },
                  ::testing::ThrowsMessage<Error>(AllOf(HasSubstr(std::string(name) + ".bin"), HasSubstr("truncated"))))
          << "cut at " << cut;
    }
    WriteBytes(Bin(name), bytes);
  }
  EXPECT_NO_THROW(ReadSparseModel(dir_.path()));
}

TEST_F(BadSparseModelTest, BinaryCountDoesNotMatchData) {
  WriteSparseModel(model_, dir_.path(), ModelFormat::kBinary);
  std::string bytes = ReadFile(Bin("images"));
  Patch<uint64_t>(&bytes, 0, 1);  // two images written, one announced
  WriteBytes(Bin("images"), bytes);
  EXPECT_THAT(ReadError(dir_.path()),
              AllOf(HasSubstr("images.bin"), HasSubstr("count does not match the data"), HasSubstr("1 images")));
  // The streamed read (without 2D points) says the same.
  SparseModelReadOptions without;
  without.points2D = false;
  EXPECT_THAT([&] { ReadSparseModel(dir_.path(), without); },
              ::testing::ThrowsMessage<Error>(AllOf(HasSubstr("images.bin"), HasSubstr("count does not match the data"))));
  Patch<uint64_t>(&bytes, 0, 1000000);
  WriteBytes(Bin("images"), bytes);
  EXPECT_THAT(ReadError(dir_.path()), AllOf(HasSubstr("images.bin"), HasSubstr("1000000")));
  EXPECT_THAT([&] { ReadSparseModel(dir_.path(), without); },
              ::testing::ThrowsMessage<Error>(AllOf(HasSubstr("images.bin"), HasSubstr("1000000"))));
  WriteSparseModel(model_, dir_.path(), ModelFormat::kBinary);
  bytes = ReadFile(Bin("points3D"));
  // points3D.bin: id 8, xyz 16, rgb 40, error 43, track_length 51.
  Patch<uint64_t>(&bytes, 51, 3);
  WriteBytes(Bin("points3D"), bytes);
  EXPECT_THAT(ReadError(dir_.path()), AllOf(HasSubstr("points3D.bin"), HasSubstr("point3D 42"),
                                            HasSubstr("track_length is 3")));
}

TEST_F(BadSparseModelTest, BinaryNaN) {
  WriteSparseModel(model_, dir_.path(), ModelFormat::kBinary);
  std::string bytes = ReadFile(Bin("cameras"));
  Patch<double>(&bytes, 32 + 8, std::numeric_limits<double>::quiet_NaN());  // fy
  WriteBytes(Bin("cameras"), bytes);
  EXPECT_THAT(ReadError(dir_.path()),
              AllOf(HasSubstr("cameras.bin"), HasSubstr("camera 7"), HasSubstr("fy"), HasSubstr("nan")));
  WriteSparseModel(model_, dir_.path(), ModelFormat::kBinary);
  bytes = ReadFile(Bin("points3D"));
  Patch<double>(&bytes, 16 + 8, std::numeric_limits<double>::quiet_NaN());  // y
  WriteBytes(Bin("points3D"), bytes);
  EXPECT_THAT(ReadError(dir_.path()),
              AllOf(HasSubstr("points3D.bin"), HasSubstr("point3D 42"), HasSubstr("field y is nan")));
  WriteSparseModel(model_, dir_.path(), ModelFormat::kBinary);
  bytes = ReadFile(Bin("images"));
  Patch<double>(&bytes, 12 + 8 * 5, std::numeric_limits<double>::infinity());  // ty of the first image
  WriteBytes(Bin("images"), bytes);
  EXPECT_THAT(ReadError(dir_.path()),
              AllOf(HasSubstr("images.bin"), HasSubstr("image 3"), HasSubstr("field ty is inf")));
}

TEST_F(BadSparseModelTest, UnreferencedAndDanglingPoints) {
  // A 2D point naming a point3D that does not exist.
  Reconstruction bad = model_;
  bad.images[1].points2D.push_back({Eigen::Vector2d(1, 1), 99});
  EXPECT_THAT([&] { bad.Check("x"); }, ::testing::ThrowsMessage<Error>(AllOf(HasSubstr("image 4"),
                                                                             HasSubstr("point3D_id 99"))));
  // A point3D whose track names a 2D point that references no point (no image references it).
  bad = model_;
  bad.images[1].points2D[0].point3D_id = kInvalidPoint3DId;
  EXPECT_THAT([&] { bad.Check("x"); }, ::testing::ThrowsMessage<Error>(AllOf(HasSubstr("point3D 42"),
                                                                             HasSubstr("does not reference it"))));
  // Through the files: write a consistent model, then break points3D.txt by hand.
  WriteSparseModel(model_, dir_.path(), ModelFormat::kText);
  WriteTextFileAtomic(Txt("points3D"), "42 1 2 3 0 0 0 0.5 3 0 4 0\n77 1 2 3 0 0 0 0.5\n");
  EXPECT_THAT(ReadError(dir_.path()), AllOf(HasSubstr("point3D 77"), HasSubstr("no image references it")));
  WriteTextFileAtomic(Txt("points3D"), "42 1 2 3 0 0 0 0.5 3 0 4 0\n77 1 2 3 0 0 0 0.5 3 0 4 0\n");
  EXPECT_THAT(ReadError(dir_.path()), AllOf(HasSubstr("point3D 77"), HasSubstr("image 3 2D point 0 does not "
                                                                               "reference it")));
  WriteTextFileAtomic(Txt("points3D"), "42 1 2 3 0 0 0 0.5 3 0 9 0\n");
  EXPECT_THAT(ReadError(dir_.path()), AllOf(HasSubstr("point3D 42"), HasSubstr("image_id 9 is not in the model")));
  // An image whose camera is missing.
  WriteSparseModel(model_, dir_.path(), ModelFormat::kText);
  WriteTextFileAtomic(Txt("cameras"), "8 PINHOLE 640 480 500 500 320 240\n");
  EXPECT_THAT(ReadError(dir_.path()), AllOf(HasSubstr("image 3"), HasSubstr("camera 7")));
}

TEST_F(BadSparseModelTest, TextErrorsNameFileLineRecordAndValue) {
  WriteSparseModel(model_, dir_.path(), ModelFormat::kText);
  WriteTextFileAtomic(Txt("cameras"), "# c\n7 RAD_TAN_THIN_PRISM_FISHEYE 640 480 1 2 3\n");
  EXPECT_THAT(ReadError(dir_.path()), AllOf(HasSubstr("cameras.txt:2"), HasSubstr("camera 7"),
                                            HasSubstr("RAD_TAN_THIN_PRISM_FISHEYE")));
  WriteTextFileAtomic(Txt("cameras"), "7 PINHOLE 640 480 500 nan 320 240\n");
  EXPECT_THAT(ReadError(dir_.path()), AllOf(HasSubstr("cameras.txt:1"), HasSubstr("fy is nan")));
  WriteTextFileAtomic(Txt("cameras"), "7 PINHOLE 640 480 500 500 320\n");
  EXPECT_THAT(ReadError(dir_.path()), AllOf(HasSubstr("camera 7"), HasSubstr("takes 4 parameters")));
  WriteTextFileAtomic(Txt("cameras"), "# Number of cameras: 2\n7 PINHOLE 640 480 500 500 320 240\n");
  EXPECT_THAT(ReadError(dir_.path()), AllOf(HasSubstr("announces 2 cameras"), HasSubstr("has 1")));
  WriteSparseModel(model_, dir_.path(), ModelFormat::kText);
  WriteTextFileAtomic(Txt("images"), "3 1 0 0 0 0 0 0 7 a.png\n10 20 42\n4 1 0 0 0 0 NaN 0 7 b.png\n10 20 42\n");
  EXPECT_THAT(ReadError(dir_.path()), AllOf(HasSubstr("images.txt:3"), HasSubstr("image 4"), HasSubstr("TY is NaN")));
  WriteTextFileAtomic(Txt("images"), "3 1 0 0 0 0 0 0 7 a.png\n10 20 42\n4 1 0 0 0 0 0 0 7 b.png\n10 20\n");
  EXPECT_THAT(ReadError(dir_.path()), AllOf(HasSubstr("images.txt:4"), HasSubstr("not a multiple of 3")));
  WriteTextFileAtomic(Txt("images"), "3 1 0 0 0 0 0 0 7 a.png\n10 20 42\n4 1 0 0 0 0 0 0 7 b.png\n10 2x0 42\n");
  EXPECT_THAT(ReadError(dir_.path()), AllOf(HasSubstr("image 4"), HasSubstr("'2x0', not a number")));
  WriteTextFileAtomic(Txt("images"), "3 0 0 0 0 0 0 0 7 a.png\n10 20 42\n");
  EXPECT_THAT(ReadError(dir_.path()), AllOf(HasSubstr("image 3"), HasSubstr("not a rotation")));
  WriteSparseModel(model_, dir_.path(), ModelFormat::kText);
  WriteTextFileAtomic(Txt("points3D"), "42 1 2 3 0 300 0 0.5 3 0 4 0\n");
  EXPECT_THAT(ReadError(dir_.path()), AllOf(HasSubstr("point3D 42"), HasSubstr("field G is '300'")));
  WriteTextFileAtomic(Txt("points3D"), "42 1 2 3 0 0 0 0.5 3 0 4\n");
  EXPECT_THAT(ReadError(dir_.path()), AllOf(HasSubstr("points3D.txt:1"), HasSubstr("pairs")));
}

// The real colmap binary reads what we write and writes what we read.
TEST(SparseModelColmapTest, ColmapModelConverterReadsOursBackIdentical) {
  const Reconstruction model = testing::MakeRandomModel(12, 80);
  test::TempDir dir;
  WriteSparseModel(model, dir / "ours_bin", ModelFormat::kBinary);
  WriteSparseModel(model, dir / "ours_txt", ModelFormat::kText);
  CreateDirectories(dir / "colmap_txt");
  CreateDirectories(dir / "colmap_bin");
  const auto convert = [&](const std::string& in, const std::string& out, const char* type) {
    const test::CommandResult result = test::RunCommand("colmap model_converter --input_path " + in +
                                                        " --output_path " + out + " --output_type " + type);
    ASSERT_EQ(result.exit_code, 0) << result.output;
  };
  convert(dir / "ours_bin", dir / "colmap_txt", "TXT");
  convert(dir / "ours_txt", dir / "colmap_bin", "BIN");
  testing::ExpectModelsNear(model, ReadSparseModel(dir / "colmap_txt"), 1e-12, "ours bin -> colmap txt");
  testing::ExpectModelsNear(model, ReadSparseModel(dir / "colmap_bin"), 1e-12, "ours txt -> colmap bin");
}

}  // namespace
}  // namespace colmap
}  // namespace mvs2
