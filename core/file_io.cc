#include "core/file_io.h"

#include <fcntl.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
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

std::string ExecutableDir() {
  std::error_code error;
  const std::filesystem::path exe = std::filesystem::read_symlink("/proc/self/exe", error);
  return error ? std::string() : exe.parent_path().string();
}

}  // namespace mvs2
