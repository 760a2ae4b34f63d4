// Little-endian binary reading and writing for COLMAP's files: a reader over a whole file held in memory (or
// streamed from it) that names the file, the record and the field when the data runs out, and plain writers for
// an ostream.
// Internal to colmap_plugin.
#pragma once

#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <memory>
#include <ostream>
#include <string>
#include <type_traits>
#include <algorithm>

#include "core/error.h"

namespace mvs2 {
namespace colmap {
namespace internal {

static_assert(sizeof(double) == 8 && sizeof(float) == 4, "COLMAP's files need IEEE float32/float64");
static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__, "COLMAP's files are little-endian; so must the host be");

// Reads from a whole file held in memory, or (Streaming) from the file itself through a window of a few MB, for
// files whose records are mostly skipped: positions, sizes and messages are the file's either way.
class BinaryReader {
 public:
  BinaryReader(std::string path, std::string data)
      : path_(std::move(path)), data_(std::move(data)), size_(data_.size()) {}

  static BinaryReader Streaming(const std::string& path) {
    BinaryReader reader(path, std::string());
    reader.file_ = std::make_unique<std::ifstream>(path, std::ios::binary);
    MVS2_CHECK(reader.file_->is_open(), path << ": cannot open the file");
    reader.file_->seekg(0, std::ios::end);
    reader.size_ = static_cast<size_t>(reader.file_->tellg());
    return reader;
  }

  // Reads one value; `record` and `field` name what is being read for the error message.
  template <typename T>
  T Read(const std::string& record, const char* field) {
    static_assert(std::is_arithmetic<T>::value, "arithmetic types only");
    MVS2_CHECK(pos_ + sizeof(T) <= size_,
               path_ << ": file is truncated: " << record << ", field " << field << " needs " << sizeof(T)
                     << " bytes at offset " << pos_ << " but the file has " << size_ << " bytes");
    Load(sizeof(T));
    T value;
    std::memcpy(&value, data_.data() + (pos_ - base_), sizeof(T));
    pos_ += sizeof(T);
    return value;
  }

  // A double that must be finite (NaN and infinity are errors naming the record and the field).
  double ReadFinite(const std::string& record, const char* field) {
    const double value = Read<double>(record, field);
    MVS2_CHECK(std::isfinite(value), path_ << ": " << record << ": field " << field << " is " << value);
    return value;
  }

  // Bytes up to a NUL, which is consumed.
  std::string ReadNulTerminated(const std::string& record, const char* field) {
    size_t end = std::string::npos;
    for (size_t want = kWindow; end == std::string::npos; want *= 2) {
      Load(std::min(want, size_ - pos_));
      end = data_.find('\0', pos_ - base_);
      if (end == std::string::npos && base_ + data_.size() >= size_) break;
    }
    MVS2_CHECK(end != std::string::npos, path_ << ": file is truncated: " << record << ", field " << field
                                               << " has no terminating NUL byte after offset " << pos_);
    std::string value = data_.substr(pos_ - base_, end - (pos_ - base_));
    pos_ = base_ + end + 1;
    return value;
  }

  // Skips `bytes` bytes (fields that the caller does not keep), which must be there.
  void Skip(uint64_t bytes, const std::string& record, const char* field) {
    MVS2_CHECK(bytes <= size_ - pos_, path_ << ": file is truncated: " << record << ", field " << field << " needs "
                                            << bytes << " bytes at offset " << pos_ << " but the file has " << size_
                                            << " bytes");
    pos_ += bytes;
  }

  // A count of records that follow, each at least `min_record_bytes` long: a count that the remaining bytes
  // cannot hold is an error here, before anything is allocated for it.
  template <typename CountT = uint64_t>
  uint64_t ReadCount(const std::string& record, const char* field, size_t min_record_bytes) {
    const uint64_t count = Read<CountT>(record, field);
    const uint64_t remaining = size_ - pos_;
    MVS2_CHECK(min_record_bytes == 0 || count <= remaining / min_record_bytes,
               path_ << ": " << record << ": " << field << " is " << count << " but only " << remaining
                     << " bytes follow (at least " << min_record_bytes << " per entry): the count does not "
                     << "match the data or the file is truncated");
    return count;
  }

  // After the last record: trailing bytes mean the count in the header does not match the data.
  void CheckEnd(uint64_t count, const char* what) const {
    MVS2_CHECK(pos_ == size_, path_ << ": " << size_ - pos_ << " bytes follow the last of the " << count << " "
                                    << what << " announced in the header: the count does not match the data");
  }

  size_t pos() const { return pos_; }
  const std::string& path() const { return path_; }

 private:
  static constexpr size_t kWindow = size_t{4} << 20;

  // Makes [pos_, pos_ + bytes) (within the file) part of the window: a no-op for a whole file.
  void Load(size_t bytes) {
    if (file_ == nullptr || (pos_ >= base_ && pos_ + bytes <= base_ + data_.size())) return;
    const size_t length = std::min(std::max(bytes, kWindow), size_ - pos_);
    data_.resize(length);
    file_->clear();
    file_->seekg(static_cast<std::streamoff>(pos_));
    file_->read(data_.data(), static_cast<std::streamsize>(length));
    MVS2_CHECK(static_cast<size_t>(file_->gcount()) == length,
               path_ << ": read " << file_->gcount() << " of " << length << " bytes at offset " << pos_);
    base_ = pos_;
  }

  std::string path_;
  std::string data_;  // the whole file, or the window [base_, base_ + data_.size())
  size_t size_ = 0;   // of the file
  size_t base_ = 0;
  size_t pos_ = 0;
  std::unique_ptr<std::ifstream> file_;
};

template <typename T>
void WriteBinary(std::ostream& out, T value) {
  static_assert(std::is_arithmetic<T>::value, "arithmetic types only");
  out.write(reinterpret_cast<const char*>(&value), sizeof(T));
}

}  // namespace internal
}  // namespace colmap
}  // namespace mvs2
