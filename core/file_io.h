// Atomic file writes and small filesystem helpers. Every writer in the project goes through WriteFileAtomic or
// WriteFileAtomicPath: the data goes to a temporary file beside the target, which is renamed over the target
// only after it was written completely. An interrupted or failed write leaves either the old file or none,
// never a partial one that a rerun would trust.
#pragma once

#include <cstdint>
#include <functional>
#include <iosfwd>
#include <memory>
#include <mutex>
#include <string>
#include <utility>
#include <vector>

namespace mvs2 {

// Calls writer(stream) on a temporary binary file, then renames it to `path`. If the writer throws or the
// stream fails, the temporary file is removed and the error (naming `path`) propagates.
void WriteFileAtomic(const std::string& path, const std::function<void(std::ostream&)>& writer);

// For libraries that write by path (OpenCV, PCL): writer(tmp_path) must create tmp_path. The temporary name
// keeps the target's extension, so format detection by extension still works.
void WriteFileAtomicPath(const std::string& path, const std::function<void(const std::string& tmp_path)>& writer);

// Writes a whole string atomically.
void WriteTextFileAtomic(const std::string& path, const std::string& contents);

// Files that belong together (fused.ply and fused.ply.vis, a sparse model's three files), committed as one: each
// Write() goes to a temporary file beside its target (flushed to disk); Commit() writes a journal listing the
// renames, renames every file into place and removes the journal. A kill before the journal is written leaves
// the old set (and temporaries that RemoveStaleTemporaries clears); a kill after it is finished by
// RecoverFileSet, which the readers of such sets call first, so a reader sees the old set or the new one. Files
// not committed are removed with the object. Write() may be called from several threads.
class AtomicFileSet {
 public:
  // Finishes an interrupted commit of the same journal first.
  explicit AtomicFileSet(std::string journal_path);
  ~AtomicFileSet();
  AtomicFileSet(const AtomicFileSet&) = delete;
  AtomicFileSet& operator=(const AtomicFileSet&) = delete;

  void Write(const std::string& path, const std::function<void(std::ostream&)>& writer);
  void Commit();

 private:
  std::string journal_;
  std::vector<std::pair<std::string, std::string>> files_;  // temporary, target
  std::mutex mutex_;
  bool committed_ = false;
};

// Finishes the commit a journal records, if one is there (true when it did). Throws naming the file when a
// rename fails.
bool RecoverFileSet(const std::string& journal_path);

// Removes the temporary files (TemporaryPathFor's names) under `dir` left by writers of this machine that are no
// longer running (killed mid-write); returns how many. Those of other machines are left alone: their pids cannot
// be checked from here.
size_t RemoveStaleTemporaries(const std::string& dir);

// Reads a whole file; throws naming the file when it cannot be opened or read.
std::string ReadFile(const std::string& path);

// Creates the folder and its parents; throws naming it on failure.
void CreateDirectories(const std::string& path);

// The folder of the running executable (from /proc/self/exe); empty when it cannot be read.
std::string ExecutableDir();

// The temporary name used for `path`: same folder, ".NAME.tmp-PID@HOST-N.EXT" (HOST: gethostname, '-' as '_'),
// unique across the machines that share a folder.
std::string TemporaryPathFor(const std::string& path);

// A new, empty folder $TMPDIR/mvs2-NAME-XXXXXX of this process's own (mkdtemp); throws naming it on failure.
// Removing it is the caller's (tests' TempDir, the benchmarks' ScratchDir).
std::string CreateTemporaryDirectory(const std::string& name);

// Every regular file under `dir` whose name and folders do not start with '.', relative and '/'-separated,
// sorted; folder links are followed.
std::vector<std::string> ListFilesRecursive(const std::string& dir);

// An absolute `path` written relative to `root` ("../shared/x" where needed), for records and reports that must
// not name one machine's folders; a relative path is returned as it is.
std::string PathRelativeTo(const std::string& path, const std::string& root);

// Bytes an unprivileged process may still write on the filesystem of `path`; throws naming it.
uint64_t FreeSpaceBytes(const std::string& path);

// Why `name` (an image name from a model or a list) is not a relative path that stays inside its folder, or ""
// when it is: empty, absolute, a "." or ".." component, an empty component ("a//b", a trailing '/'), or a control
// character. Folders ("sub/0001.png") are fine.
std::string WhyNotARelativeName(const std::string& name);

// Removes a file or a folder with everything in it; a missing path is fine, a failure throws naming it.
void RemoveAll(const std::string& path);

// An exclusive advisory lock (flock) on a file, created when missing, held until the object is destroyed (or
// the process ends): it tells two processes that work in one folder apart.
class FileLock {
 public:
  // Opens (creates) `path`; throws naming it when it cannot.
  explicit FileLock(const std::string& path);
  ~FileLock();
  FileLock(const FileLock&) = delete;
  FileLock& operator=(const FileLock&) = delete;

  // Takes the lock without waiting; false when another process holds it.
  bool TryLock();
  const std::string& path() const { return path_; }

 private:
  std::string path_;
  int fd_ = -1;
};

// The lock of a workspace that mvs2-pipeline or `mvs2 sfm` writes: `folder`/.mvs2/lock (the folders created),
// taken without waiting and held until the returned object goes. Throws naming the folder when another process
// holds it, so no two of them write one workspace at once.
std::unique_ptr<FileLock> LockWorkspace(const std::string& folder);

}  // namespace mvs2
