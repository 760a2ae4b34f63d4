// Atomic file writes and small filesystem helpers. Every writer in the project goes through WriteFileAtomic or
// WriteFileAtomicPath: the data goes to a temporary file beside the target, which is renamed over the target
// only after it was written completely. An interrupted or failed write leaves either the old file or none,
// never a partial one that a rerun would trust.
#pragma once

#include <functional>
#include <iosfwd>
#include <string>

namespace mvs2 {

// Calls writer(stream) on a temporary binary file, then renames it to `path`. If the writer throws or the
// stream fails, the temporary file is removed and the error (naming `path`) propagates.
void WriteFileAtomic(const std::string& path, const std::function<void(std::ostream&)>& writer);

// For libraries that write by path (OpenCV, PCL): writer(tmp_path) must create tmp_path. The temporary name
// keeps the target's extension, so format detection by extension still works.
void WriteFileAtomicPath(const std::string& path, const std::function<void(const std::string& tmp_path)>& writer);

// Writes a whole string atomically.
void WriteTextFileAtomic(const std::string& path, const std::string& contents);

// Reads a whole file; throws naming the file when it cannot be opened or read.
std::string ReadFile(const std::string& path);

// Creates the folder and its parents; throws naming it on failure.
void CreateDirectories(const std::string& path);

// The folder of the running executable (from /proc/self/exe); empty when it cannot be read.
std::string ExecutableDir();

// The temporary name used for `path`: same folder, ".NAME.tmp-PID-N.EXT".
std::string TemporaryPathFor(const std::string& path);

}  // namespace mvs2
