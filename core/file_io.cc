#include "core/file_io.h"

#include <fcntl.h>
#include <sys/file.h>
#include <sys/statvfs.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "core/error.h"

namespace fs = std::filesystem;

namespace mvs2 {

namespace {

// Flushes the file's data to disk so that the rename never exposes an empty file after a crash.
void SyncFile(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY);
  if (fd >= 0) {
    ::fsync(fd);
    ::close(fd);
  }
}

void RemoveQuietly(const std::string& path) {
  std::error_code ec;
  fs::remove(path, ec);
}

void CommitTemporary(const std::string& tmp, const std::string& path) {
  SyncFile(tmp);
  std::error_code ec;
  fs::rename(tmp, path, ec);
  if (ec) {
    RemoveQuietly(tmp);
    MVS2_THROW(path << ": cannot move the written file into place: " << ec.message());
  }
}

}  // namespace

std::string TemporaryPathFor(const std::string& path) {
  static std::atomic<unsigned> counter{0};
  const fs::path target(path);
  std::ostringstream name;
  name << "." << target.stem().string() << ".tmp-" << ::getpid() << "-" << counter++
       << target.extension().string();
  return (target.parent_path() / name.str()).string();
}

void WriteFileAtomic(const std::string& path, const std::function<void(std::ostream&)>& writer) {
  const std::string tmp = TemporaryPathFor(path);
  try {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    MVS2_CHECK(out.is_open(), path << ": cannot open for writing: " << std::strerror(errno));
    writer(out);
    out.flush();
    MVS2_CHECK(out.good(), path << ": write failed (disk full?)");
    out.close();
    MVS2_CHECK(!out.fail(), path << ": closing the written file failed (disk full?)");
  } catch (...) {
    RemoveQuietly(tmp);
    throw;
  }
  CommitTemporary(tmp, path);
}

void WriteFileAtomicPath(const std::string& path, const std::function<void(const std::string&)>& writer) {
  const std::string tmp = TemporaryPathFor(path);
  try {
    writer(tmp);
    std::error_code ec;
    MVS2_CHECK(fs::is_regular_file(tmp, ec), path << ": the writer did not produce a file");
  } catch (...) {
    RemoveQuietly(tmp);
    throw;
  }
  CommitTemporary(tmp, path);
}

void WriteTextFileAtomic(const std::string& path, const std::string& contents) {
  WriteFileAtomic(path, [&](std::ostream& out) { out << contents; });
}

std::string ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  MVS2_CHECK(in.is_open(), path << ": cannot open for reading: " << std::strerror(errno));
  std::ostringstream buffer;
  buffer << in.rdbuf();
  MVS2_CHECK(!in.bad(), path << ": read failed");
  return buffer.str();
}

void CreateDirectories(const std::string& path) {
  std::error_code ec;
  fs::create_directories(path, ec);
  MVS2_CHECK(!ec && fs::is_directory(path), path << ": cannot create folder: " << ec.message());
}

std::string CreateTemporaryDirectory(const std::string& name) {
  std::string pattern = (fs::temp_directory_path() / ("mvs2-" + name + "-XXXXXX")).string();
  MVS2_CHECK(::mkdtemp(pattern.data()) != nullptr,
             pattern << ": cannot create a temporary folder: " << std::strerror(errno));
  return pattern;
}

std::vector<std::string> ListFilesRecursive(const std::string& dir) {
  std::vector<std::string> files;
  for (auto it = fs::recursive_directory_iterator(dir, fs::directory_options::follow_directory_symlink);
       it != fs::recursive_directory_iterator(); ++it) {
    const std::string leaf = it->path().filename().string();
    if (!leaf.empty() && leaf[0] == '.') {
      if (it->is_directory()) it.disable_recursion_pending();
      continue;
    }
    if (it->is_regular_file()) files.push_back(fs::relative(it->path(), dir).generic_string());
  }
  std::sort(files.begin(), files.end());
  return files;
}

std::string PathRelativeTo(const std::string& path, const std::string& root) {
  const fs::path p(path);
  if (!p.is_absolute()) return path;
  fs::path base = fs::absolute(root).lexically_normal();
  if (base.filename().empty() && base.has_parent_path()) base = base.parent_path();  // "/a/b/" from "/a/b/."
  const fs::path relative = p.lexically_normal().lexically_relative(base);
  return relative.empty() ? path : relative.generic_string();
}

uint64_t FreeSpaceBytes(const std::string& path) {
  struct statvfs info {};
  MVS2_CHECK(::statvfs(path.c_str(), &info) == 0, path << ": cannot query free space: " << std::strerror(errno));
  return static_cast<uint64_t>(info.f_bavail) * info.f_frsize;
}

void RemoveAll(const std::string& path) {
  std::error_code ec;
  fs::remove_all(path, ec);
  MVS2_CHECK(!ec, path << ": cannot remove: " << ec.message());
}

FileLock::FileLock(const std::string& path) : path_(path) {
  fd_ = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  MVS2_CHECK(fd_ >= 0, path << ": cannot open the lock file: " << std::strerror(errno));
}

FileLock::~FileLock() {
  if (fd_ >= 0) ::close(fd_);
}

bool FileLock::TryLock() { return ::flock(fd_, LOCK_EX | LOCK_NB) == 0; }

std::string ExecutableDir() {
  std::error_code error;
  const std::filesystem::path exe = std::filesystem::read_symlink("/proc/self/exe", error);
  return error ? std::string() : exe.parent_path().string();
}

}  // namespace mvs2
