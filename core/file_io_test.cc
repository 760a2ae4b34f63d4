#include "core/file_io.h"

#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>

#include "core/error.h"
#include "tests/test_util.h"

namespace fs = std::filesystem;

namespace mvs2 {
namespace {

size_t CountEntries(const std::string& dir) {
  return static_cast<size_t>(std::distance(fs::directory_iterator(dir), fs::directory_iterator()));
}

TEST(AtomicWrite, WritesAndReplaces) {
  test::TempDir dir;
  const std::string path = dir / "depth.bin";
  WriteTextFileAtomic(path, "first");
  EXPECT_EQ(ReadFile(path), "first");
  WriteFileAtomic(path, [](std::ostream& out) { out << "second, longer"; });
  EXPECT_EQ(ReadFile(path), "second, longer");
  EXPECT_EQ(CountEntries(dir.path()), 1u);
}

TEST(AtomicWrite, ThrowingWriterLeavesNoPartialFile) {
  test::TempDir dir;
  const std::string path = dir / "fused.ply";
  EXPECT_THROW(WriteFileAtomic(path,
                               [](std::ostream& out) {
                                 out << std::string(1 << 20, 'x');  // half-written data
                                 throw Error("interrupted");
                               }),
               Error);
  EXPECT_FALSE(fs::exists(path));
  EXPECT_EQ(CountEntries(dir.path()), 0u) << "the temporary file was left behind";
}

TEST(AtomicWrite, ThrowingWriterKeepsTheOldFile) {
  test::TempDir dir;
  const std::string path = dir / "patch-match.cfg";
  WriteTextFileAtomic(path, "old");
  EXPECT_THROW(WriteFileAtomic(path,
                               [](std::ostream& out) {
                                 out << "new but incomplete";
                                 throw std::runtime_error("killed");
                               }),
               std::runtime_error);
  EXPECT_EQ(ReadFile(path), "old");
  EXPECT_EQ(CountEntries(dir.path()), 1u);
}

TEST(AtomicWrite, PathWriterKeepsExtensionAndCleansUp) {
  test::TempDir dir;
  const std::string path = dir / "thumb.png";
  std::string seen;
  WriteFileAtomicPath(path, [&](const std::string& tmp) {
    seen = tmp;
    std::ofstream(tmp) << "png";
  });
  EXPECT_EQ(fs::path(seen).extension(), ".png");
  EXPECT_EQ(fs::path(seen).parent_path(), fs::path(dir.path()));
  EXPECT_EQ(ReadFile(path), "png");
  EXPECT_THROW(WriteFileAtomicPath(dir / "never.png", [](const std::string&) {}), Error);
  EXPECT_THROW(WriteFileAtomicPath(dir / "half.png",
                                   [](const std::string& tmp) {
                                     std::ofstream(tmp) << "half";
                                     throw Error("failed");
                                   }),
               Error);
  EXPECT_EQ(CountEntries(dir.path()), 1u);
}

TEST(AtomicWrite, ErrorsNameThePath) {
  test::TempDir dir;
  const std::string path = dir / "missing_folder/file.bin";
  try {
    WriteTextFileAtomic(path, "x");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
  }
  EXPECT_THROW(ReadFile(dir / "nope.txt"), Error);
}

TEST(Files, CreateDirectories) {
  test::TempDir dir;
  CreateDirectories(dir / "a/b/c");
  EXPECT_TRUE(fs::is_directory(dir / "a/b/c"));
  WriteTextFileAtomic(dir / "file", "x");
  EXPECT_THROW(CreateDirectories(dir / "file/sub"), Error);
}

TEST(Files, ListFilesRecursiveSkipsHiddenNamesAndSorts) {
  test::TempDir dir;
  for (const char* name : {"b.txt", "a/c.txt", "a/.hidden", ".git/config", "a/d/e.txt"}) {
    CreateDirectories((fs::path(dir.path()) / name).parent_path().string());
    WriteTextFileAtomic(dir / name, "x");
  }
  EXPECT_EQ(ListFilesRecursive(dir.path()), (std::vector<std::string>{"a/c.txt", "a/d/e.txt", "b.txt"}));
}

TEST(Files, RemoveAllTakesFoldersAndMissingPaths) {
  test::TempDir dir;
  CreateDirectories(dir / "a/b");
  WriteTextFileAtomic(dir / "a/b/f", "x");
  RemoveAll(dir / "a");
  EXPECT_FALSE(fs::exists(dir / "a"));
  RemoveAll(dir / "never_there");
  EXPECT_GT(FreeSpaceBytes(dir.path()), 0u);
  EXPECT_THROW(FreeSpaceBytes(dir / "never_there"), Error);
}

TEST(Files, PathRelativeToARoot) {
  EXPECT_EQ(PathRelativeTo("/project/root/models/a.pt", "/project/root"), "models/a.pt");
  EXPECT_EQ(PathRelativeTo("/project/root/../shared/data/x", "/project/root"), "../shared/data/x");
  EXPECT_EQ(PathRelativeTo("/project/root/models/a.pt", "/project/root/."), "models/a.pt");
  EXPECT_EQ(PathRelativeTo("/project/root", "/project/root"), ".");
  EXPECT_EQ(PathRelativeTo("models/a.pt", "/elsewhere"), "models/a.pt");
  EXPECT_EQ(PathRelativeTo((fs::current_path() / "docs/x.md").string(), "."), "docs/x.md");
}

TEST(Files, FileLockIsExclusive) {
  test::TempDir dir;
  FileLock lock(dir / "lock");
  ASSERT_TRUE(lock.TryLock());
  EXPECT_EQ(lock.path(), dir / "lock");
  // flock locks belong to the open file: a second open, even in this process, does not get it.
  FileLock other(dir / "lock");
  EXPECT_FALSE(other.TryLock());
  EXPECT_THROW(FileLock(dir / "no_folder/lock"), Error);
}

}  // namespace
}  // namespace mvs2
