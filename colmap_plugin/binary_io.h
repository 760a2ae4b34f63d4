// Little-endian binary reading and writing for COLMAP's files: a reader over a whole file held in memory that
// names the file, the record and the field when the data runs out, and plain writers for an ostream.
// Internal to colmap_plugin.
#pragma once

#include <cmath>
#include <cstdint>
#include <cstring>
#include <ostream>
#include <string>
#include <type_traits>

#include "core/error.h"

namespace mvs2 {
namespace colmap {
namespace internal {

static_assert(sizeof(double) == 8 && sizeof(float) == 4, "COLMAP's files need IEEE float32/float64");
static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__, "COLMAP's files are little-endian; so must the host be");

class BinaryReader {
 public:
  BinaryReader(std::string path, std::string data) : path_(std::move(path)), data_(std::move(data)) {}

  // Reads one value; `record` and `field` name what is being read for the error message.
  template <typename T>
  T Read(const std::string& record, const char* field) {
    static_assert(std::is_arithmetic<T>::value, "arithmetic types only");
    MVS2_CHECK(pos_ + sizeof(T) <= data_.size(),
               path_ << ": file is truncated: " << record << ", field " << field << " needs " << sizeof(T)
                     << " bytes at offset " << pos_ << " but the file has " << data_.size() << " bytes");
    T value;
    std::memcpy(&value, data_.data() + pos_, sizeof(T));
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
    const size_t end = data_.find('\0', pos_);
    MVS2_CHECK(end != std::string::npos, path_ << ": file is truncated: " << record << ", field " << field
                                               << " has no terminating NUL byte after offset " << pos_);
    std::string value = data_.substr(pos_, end - pos_);
    pos_ = end + 1;
    return value;
  }

  // A count of records that follow, each at least `min_record_bytes` long: a count that the remaining bytes
  // cannot hold is an error here, before anything is allocated for it.
  template <typename CountT = uint64_t>
  uint64_t ReadCount(const std::string& record, const char* field, size_t min_record_bytes) {
    const uint64_t count = Read<CountT>(record, field);
    const uint64_t remaining = data_.size() - pos_;
    MVS2_CHECK(min_record_bytes == 0 || count <= remaining / min_record_bytes,
               path_ << ": " << record << ": " << field << " is " << count << " but only " << remaining
                     << " bytes follow (at least " << min_record_bytes << " per entry): the count does not "
                     << "match the data or the file is truncated");
    return count;
  }

  // After the last record: trailing bytes mean the count in the header does not match the data.
  void CheckEnd(uint64_t count, const char* what) const {
    MVS2_CHECK(pos_ == data_.size(), path_ << ": " << data_.size() - pos_ << " bytes follow the last of the "
                                           << count << " " << what << " announced in the header: the count "
                                           << "does not match the data");
  }

  size_t pos() const { return pos_; }
  const std::string& path() const { return path_; }

 private:
  std::string path_;
  std::string data_;
  size_t pos_ = 0;
};

template <typename T>
void WriteBinary(std::ostream& out, T value) {
  static_assert(std::is_arithmetic<T>::value, "arithmetic types only");
  out.write(reinterpret_cast<const char*>(&value), sizeof(T));
}

}  // namespace internal
}  // namespace colmap
}  // namespace mvs2
