#include "core/file_io.h"

#include <sys/wait.h>
#include <unistd.h>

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

TEST(Files, AWorkspaceIsLockedOnceAndTheSecondLockNamesTheFolder) {
  test::TempDir dir;
  const std::string workspace = dir / "ws";
  {
    const std::unique_ptr<FileLock> lock = LockWorkspace(workspace);
    EXPECT_EQ(lock->path(), workspace + "/.mvs2/lock");
    try {
      LockWorkspace(workspace);
      ADD_FAILURE() << "a second lock of " << workspace;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(workspace + ": another mvs2-pipeline or mvs2 sfm is running in this folder"),
                std::string::npos)
          << e.what();
    }
  }
  EXPECT_NE(LockWorkspace(workspace), nullptr);  // free again once the first is gone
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

TEST(Files, RelativeNamesStayInsideTheirFolder) {
  for (const char* good : {"0001.png", "sub/0001.png", "a b/c d.jpg", "..hidden.png", "x..y/z"}) {
    EXPECT_EQ(WhyNotARelativeName(good), "") << good;
  }
  EXPECT_EQ(WhyNotARelativeName(""), "it is empty");
  EXPECT_EQ(WhyNotARelativeName("/abs.png"), "it is absolute");
  EXPECT_EQ(WhyNotARelativeName("../x.png"), "it has a '..' component");
  EXPECT_EQ(WhyNotARelativeName("a/../../x.png"), "it has a '..' component");
  EXPECT_EQ(WhyNotARelativeName("./x.png"), "it has a '.' component");
  EXPECT_EQ(WhyNotARelativeName("a//x.png"), "it has an empty folder name ('//' or a trailing '/')");
  EXPECT_EQ(WhyNotARelativeName("a/"), "it has an empty folder name ('//' or a trailing '/')");
  EXPECT_EQ(WhyNotARelativeName("a\nb"), "it holds a control character");
}

TEST(AtomicFileSet, CommitsEveryFileOrNone) {
  test::TempDir dir;
  WriteTextFileAtomic(dir / "a", "old a");
  WriteTextFileAtomic(dir / "b", "old b");
  {
    AtomicFileSet set(dir / ".pair.commit");
    set.Write(dir / "a", [](std::ostream& out) { out << "new a"; });
    set.Write(dir / "b", [](std::ostream& out) { out << "new b"; });
    // Written but not committed: the old pair is what a reader sees.
    EXPECT_EQ(ReadFile(dir / "a"), "old a");
    EXPECT_EQ(ReadFile(dir / "b"), "old b");
  }  // destroyed without Commit: the temporaries go
  EXPECT_EQ(ReadFile(dir / "a"), "old a");
  EXPECT_EQ(CountEntries(dir.path()), 2u);  // no hidden temporaries left

  AtomicFileSet set(dir / ".pair.commit");
  set.Write(dir / "a", [](std::ostream& out) { out << "new a"; });
  set.Write(dir / "b", [](std::ostream& out) { out << "new b"; });
  set.Commit();
  EXPECT_EQ(ReadFile(dir / "a"), "new a");
  EXPECT_EQ(ReadFile(dir / "b"), "new b");
  EXPECT_FALSE(fs::exists(dir / ".pair.commit"));
}

TEST(AtomicFileSet, AnInterruptedCommitIsFinishedByRecovery) {
  test::TempDir dir;
  WriteTextFileAtomic(dir / "a", "old a");
  WriteTextFileAtomic(dir / "b", "old b");
  // What a kill between the two renames of a commit leaves: the journal, "a" already moved, "b"'s temporary.
  WriteTextFileAtomic(dir / "a", "new a");
  WriteTextFileAtomic(dir / ".b.tmp-1-1", "new b");
  WriteTextFileAtomic(dir / ".pair.commit", (dir / ".a.tmp-1-0") + "\t" + (dir / "a") + "\n" + (dir / ".b.tmp-1-1") +
                                                "\t" + (dir / "b") + "\nend\n");
  EXPECT_TRUE(RecoverFileSet(dir / ".pair.commit"));
  EXPECT_EQ(ReadFile(dir / "a"), "new a");
  EXPECT_EQ(ReadFile(dir / "b"), "new b");
  EXPECT_FALSE(fs::exists(dir / ".pair.commit"));
  EXPECT_FALSE(fs::exists(dir / ".b.tmp-1-1"));
  EXPECT_FALSE(RecoverFileSet(dir / ".pair.commit"));  // nothing left to do
  // A journal cut short (not ours: ours is written atomically) changes nothing.
  WriteTextFileAtomic(dir / ".c.tmp-1-2", "new c");
  WriteTextFileAtomic(dir / ".pair.commit", (dir / ".c.tmp-1-2") + "\t" + (dir / "c") + "\n");
  EXPECT_FALSE(RecoverFileSet(dir / ".pair.commit"));
  EXPECT_FALSE(fs::exists(dir / "c"));
}

TEST(AtomicFileSet, ACopiedFolderFinishesItsOwnInterruptedCommit) {
  // The journal names the files of its own folder from there: a copy of the folder (a workspace copied or moved
  // mid-commit) finishes the copy's set and leaves the original alone.
  test::TempDir dir;
  const fs::path ws = dir / "ws", copy = dir / "copy";
  CreateDirectories(ws);
  WriteTextFileAtomic(ws / "a", "new a");
  WriteTextFileAtomic(ws / ".b.tmp-1-1", "new b");
  const std::string here = "./";  // the journal's own folder
  WriteTextFileAtomic(ws / ".pair.commit", here + ".a.tmp-1-0\t" + here + "a\n" + here + ".b.tmp-1-1\t" + here +
                                               "b\nend\n");
  fs::copy(ws, copy, fs::copy_options::recursive);
  EXPECT_TRUE(RecoverFileSet(copy / ".pair.commit"));
  EXPECT_EQ(ReadFile(copy / "b"), "new b");
  EXPECT_FALSE(fs::exists(ws / "b"));
  EXPECT_TRUE(fs::exists(ws / ".b.tmp-1-1"));

  // What Commit writes: a rename that fails (the target is a folder with a file in it) leaves its journal.
  const fs::path other = dir / "other";
  CreateDirectories(other / "b" / "full");
  AtomicFileSet set(other / ".pair.commit");
  set.Write(other / "a", [](std::ostream& out) { out << "new a"; });
  set.Write(other / "b", [](std::ostream& out) { out << "new b"; });
  EXPECT_THROW(set.Commit(), Error);
  const std::string journal = ReadFile(other / ".pair.commit");
  EXPECT_EQ(journal.find(dir.path()), std::string::npos) << journal;
  EXPECT_NE(journal.find("\t" + here + "a\n"), std::string::npos) << journal;
  EXPECT_NE(journal.find("\t" + here + "b\n"), std::string::npos) << journal;
}

TEST(AtomicFileSet, StaleTemporariesOfDeadWritersAreRemoved) {
  test::TempDir dir;
  CreateDirectories(dir / "sub");
  // A pid that is not running: a child that has exited and been reaped.
  const pid_t child = ::fork();
  if (child == 0) ::_exit(0);
  int status = 0;
  ::waitpid(child, &status, 0);
  const std::string dead = std::to_string(child), alive = std::to_string(::getpid());
  WriteTextFileAtomic(dir / ("sub/.fused.tmp-" + dead + "-3.ply"), "x");
  WriteTextFileAtomic(dir / (".map.tmp-" + dead + "-0.bin"), "x");
  WriteTextFileAtomic(dir / (".mine.tmp-" + alive + "-0.bin"), "x");  // this process's: in flight
  WriteTextFileAtomic(dir / ".hidden.txt", "x");                     // not a temporary
  WriteTextFileAtomic(dir / "map.tmp-5-0.bin", "x");                  // not hidden: not ours
  // This machine's name, as TemporaryPathFor writes it: a dead pid here is stale, on another machine it may run.
  const std::string own = fs::path(TemporaryPathFor(dir / "x.bin")).filename().string();
  ASSERT_EQ(own.find(".x.tmp-" + alive + "@"), 0u) << own;
  const std::string host = own.substr(own.find('@') + 1, own.rfind('-') - own.find('@') - 1);
  WriteTextFileAtomic(dir / (".here.tmp-" + dead + "@" + host + "-4.bin"), "x");
  WriteTextFileAtomic(dir / (".there.tmp-" + dead + "@" + host + "x-4.bin"), "x");
  EXPECT_EQ(RemoveStaleTemporaries(dir.path()), 3u);
  EXPECT_FALSE(fs::exists(dir / (".here.tmp-" + dead + "@" + host + "-4.bin")));
  EXPECT_TRUE(fs::exists(dir / (".there.tmp-" + dead + "@" + host + "x-4.bin")));
  EXPECT_FALSE(fs::exists(dir / ("sub/.fused.tmp-" + dead + "-3.ply")));
  EXPECT_FALSE(fs::exists(dir / (".map.tmp-" + dead + "-0.bin")));
  EXPECT_TRUE(fs::exists(dir / (".mine.tmp-" + alive + "-0.bin")));
  EXPECT_TRUE(fs::exists(dir / ".hidden.txt"));
  EXPECT_TRUE(fs::exists(dir / "map.tmp-5-0.bin"));
}

}  // namespace
}  // namespace mvs2
