#include "core/file_io.h"

#include <fcntl.h>
#include <signal.h>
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
#include <mutex>
#include <sstream>

#include "core/error.h"

namespace fs = std::filesystem;

namespace mvs2 {

namespace {

// Flushes the file's data to disk so that the rename never exposes an empty file after a crash. A failed
// fsync (EIO, ENOSPC, EDQUOT: the data did not reach the disk) is an error naming `what`; filesystems that
// cannot sync (EINVAL, EROFS on some special ones) are left alone.
void SyncFile(const std::string& path, const std::string& what) {
  const int fd = ::open(path.c_str(), O_RDONLY);
  MVS2_CHECK(fd >= 0, what << ": cannot reopen the written file to flush it: " << std::strerror(errno));
  const int rc = ::fsync(fd);
  const int error = errno;
  ::close(fd);
  MVS2_CHECK(rc == 0 || error == EINVAL || error == EROFS,
             what << ": flushing the written file to disk failed: " << std::strerror(error));
}

// Makes a rename durable: the folder's entry is flushed too (errors ignored: not every filesystem can).
void SyncFolder(const std::string& dir) {
  const int fd = ::open(dir.empty() ? "." : dir.c_str(), O_RDONLY | O_DIRECTORY);
  if (fd >= 0) {
    ::fsync(fd);
    ::close(fd);
  }
}

// Why a stream write failed: the system's reason where the failed write() left one that a write can have
// ("No space left on device"); errno is not the stream's to set, so any other value is not trusted.
std::string WriteError() {
  const int error = errno;
  if (error == ENOSPC || error == EDQUOT || error == EFBIG || error == EIO) return std::strerror(error);
  return "the stream failed (disk full?)";
}

void RemoveQuietly(const std::string& path) {
  std::error_code ec;
  fs::remove(path, ec);
}

// Writes the stream of `writer` to `tmp` flushed to disk, not renamed; throws naming `path`, and then
// `tmp` is gone.
void WriteTemporary(const std::string& tmp, const std::string& path, const std::function<void(std::ostream&)>& writer) {
  try {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    MVS2_CHECK(out.is_open(), path << ": cannot open for writing: " << std::strerror(errno));
    errno = 0;
    writer(out);
    out.flush();
    MVS2_CHECK(out.good(), path << ": write failed: " << WriteError());
    out.close();
    MVS2_CHECK(!out.fail(), path << ": closing the written file failed: " << WriteError());
    SyncFile(tmp, path);
  } catch (...) {
    RemoveQuietly(tmp);
    throw;
  }
}

void RenameInto(const std::string& tmp, const std::string& path) {
  std::error_code ec;
  fs::rename(tmp, path, ec);
  if (ec) {
    RemoveQuietly(tmp);
    MVS2_THROW(path << ": cannot move the written file into place: " << ec.message());
  }
}

void CommitTemporary(const std::string& tmp, const std::string& path) {
  try {
    SyncFile(tmp, path);
  } catch (...) {
    RemoveQuietly(tmp);
    throw;
  }
  RenameInto(tmp, path);
}

}  // namespace

namespace {

// This machine's name as temporaries carry it: processes of several machines write into one shared folder (the
// chunks of a Slurm job array), where a pid alone names no process. '-' and '/' are kept out of it.
const std::string& HostTag() {
  static const std::string tag = [] {
    char host[256] = {};
    if (::gethostname(host, sizeof(host) - 1) != 0 || host[0] == '\0') return std::string("localhost");
    std::string name(host);
    for (char& c : name) {
      if (c == '-' || c == '/' || c == '@') c = '_';
    }
    return name;
  }();
  return tag;
}

}  // namespace

std::string TemporaryPathFor(const std::string& path) {
  static std::atomic<unsigned> counter{0};
  const fs::path target(path);
  std::ostringstream name;
  name << "." << target.stem().string() << ".tmp-" << ::getpid() << "@" << HostTag() << "-" << counter++
       << target.extension().string();
  return (target.parent_path() / name.str()).string();
}

void WriteFileAtomic(const std::string& path, const std::function<void(std::ostream&)>& writer) {
  const std::string tmp = TemporaryPathFor(path);
  WriteTemporary(tmp, path, writer);
  RenameInto(tmp, path);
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

namespace {

// The journal: one "TMP\tTARGET" line per file, then "end". A path under the journal's folder is written as
// "./" and its path from there, so that a copied or moved folder finishes its own set, not the original's; other
// paths (and every path of journals written before) as given.
std::string JournalEntry(const std::string& path, const fs::path& folder) {
  const fs::path relative = fs::path(path).lexically_relative(folder);
  if (folder.empty() || relative.empty() || *relative.begin() == "..") return path;
  return "./" + relative.string();
}

std::string FromJournalEntry(const std::string& entry, const fs::path& folder) {
  if (entry.rfind("./", 0) != 0) return entry;
  return (folder / entry.substr(2)).string();
}

std::vector<std::pair<std::string, std::string>> ReadJournal(const std::string& journal, bool* complete) {
  std::vector<std::pair<std::string, std::string>> renames;
  const fs::path folder = fs::path(journal).parent_path();
  std::istringstream lines(ReadFile(journal));
  std::string line;
  *complete = false;
  while (std::getline(lines, line)) {
    if (line == "end") {
      *complete = true;
      break;
    }
    const size_t tab = line.find('\t');
    if (tab == std::string::npos) break;
    renames.emplace_back(FromJournalEntry(line.substr(0, tab), folder),
                         FromJournalEntry(line.substr(tab + 1), folder));
  }
  return renames;
}

}  // namespace

AtomicFileSet::AtomicFileSet(std::string journal_path) : journal_(std::move(journal_path)) {
  RecoverFileSet(journal_);
}

AtomicFileSet::~AtomicFileSet() {
  if (committed_) return;
  for (const auto& entry : files_) RemoveQuietly(entry.first);
}

void AtomicFileSet::Write(const std::string& path, const std::function<void(std::ostream&)>& writer) {
  const std::string tmp = TemporaryPathFor(path);
  WriteTemporary(tmp, path, writer);
  std::lock_guard<std::mutex> lock(mutex_);
  files_.emplace_back(tmp, path);
}

void AtomicFileSet::Commit() {
  MVS2_CHECK(!committed_, journal_ << ": the file set was committed already");
  std::ostringstream journal;
  const fs::path folder = fs::path(journal_).parent_path();
  for (const auto& entry : files_) {
    journal << JournalEntry(entry.first, folder) << '\t' << JournalEntry(entry.second, folder) << '\n';
  }
  journal << "end\n";
  // Once the journal is on disk the new set is decided: a kill from here on is finished by RecoverFileSet.
  WriteTextFileAtomic(journal_, journal.str());
  SyncFolder(fs::path(journal_).parent_path().string());
  for (const auto& entry : files_) {
    std::error_code ec;
    fs::rename(entry.first, entry.second, ec);
    MVS2_CHECK(!ec, entry.second << ": cannot move the written file into place: " << ec.message() << " (rerun: "
                                 << journal_ << " finishes the set)");
    SyncFolder(fs::path(entry.second).parent_path().string());
  }
  committed_ = true;
  RemoveQuietly(journal_);
}

bool RecoverFileSet(const std::string& journal_path) {
  std::error_code ec;
  if (!fs::is_regular_file(journal_path, ec)) return false;
  bool complete = false;
  const auto renames = ReadJournal(journal_path, &complete);
  if (complete) {
    for (const auto& entry : renames) {
      if (!fs::exists(entry.first, ec)) continue;  // moved before the interruption
      fs::rename(entry.first, entry.second, ec);
      MVS2_CHECK(!ec, entry.second << ": cannot finish the interrupted write recorded in " << journal_path << ": "
                                   << ec.message());
    }
  }
  // An incomplete journal was itself interrupted (it is written atomically, so this is a foreign file): nothing
  // was renamed, the old set stands.
  RemoveQuietly(journal_path);
  return complete;
}

std::string WhyNotARelativeName(const std::string& name) {
  if (name.empty()) return "it is empty";
  if (name[0] == '/') return "it is absolute";
  for (const char c : name) {
    if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f) return "it holds a control character";
  }
  size_t begin = 0;
  while (true) {
    const size_t end = name.find('/', begin);
    const std::string part = name.substr(begin, end == std::string::npos ? std::string::npos : end - begin);
    if (part.empty()) return "it has an empty folder name ('//' or a trailing '/')";
    if (part == "..") return "it has a '..' component";
    if (part == ".") return "it has a '.' component";
    if (end == std::string::npos) break;
    begin = end + 1;
  }
  return "";
}

size_t RemoveStaleTemporaries(const std::string& dir) {
  size_t removed = 0;
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return 0;
  for (auto it = fs::recursive_directory_iterator(dir, fs::directory_options::skip_permission_denied, ec);
       !ec && it != fs::recursive_directory_iterator(); it.increment(ec)) {
    if (!it->is_regular_file(ec)) continue;
    // ".STEM.tmp-PID@HOST-N.EXT", as TemporaryPathFor names them (".STEM.tmp-PID-N.EXT" before hosts were named).
    const std::string name = it->path().filename().string();
    const size_t at = name.find(".tmp-");
    if (name.empty() || name[0] != '.' || at == std::string::npos) continue;
    char* end = nullptr;
    const long pid = std::strtol(name.c_str() + at + 5, &end, 10);
    // ".tmp-PID@HOST-N": another machine's writer may be running; only this machine's pids can be checked.
    if (*end == '@' && std::string(end + 1).rfind(HostTag() + "-", 0) != 0) continue;
    if (pid <= 0 || pid == ::getpid()) continue;
    if (::kill(static_cast<pid_t>(pid), 0) == 0 || errno == EPERM) continue;  // its writer is still running
    std::error_code remove_ec;
    if (fs::remove(it->path(), remove_ec)) ++removed;
  }
  return removed;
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

std::unique_ptr<FileLock> LockWorkspace(const std::string& folder) {
  const std::string dir = (fs::path(folder) / ".mvs2").string();
  CreateDirectories(dir);
  auto lock = std::make_unique<FileLock>((fs::path(dir) / "lock").string());
  MVS2_CHECK(lock->TryLock(), folder << ": another mvs2-pipeline or mvs2 sfm is running in this folder ("
                                     << lock->path() << " is locked)");
  return lock;
}

std::string ExecutableDir() {
  std::error_code error;
  const std::filesystem::path exe = std::filesystem::read_symlink("/proc/self/exe", error);
  return error ? std::string() : exe.parent_path().string();
}

}  // namespace mvs2
