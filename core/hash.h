// Content fingerprints for resume records (not cryptographic): 64-bit FNV-1a and its hex form.
#pragma once

#include <cstdint>
#include <cstdio>
#include <string>

namespace mvs2 {

// FNV-1a over `bytes`, continuing from `hash` so that several pieces chain into one fingerprint.
inline uint64_t Fnv1a64(const std::string& bytes, uint64_t hash = 1469598103934665603ull) {
  for (const char c : bytes) {
    hash ^= static_cast<uint8_t>(c);
    hash *= 1099511628211ull;
  }
  return hash;
}

// 16 lowercase hex digits.
inline std::string HexDigest(uint64_t value) {
  char text[17];
  std::snprintf(text, sizeof(text), "%016llx", static_cast<unsigned long long>(value));
  return text;
}

}  // namespace mvs2
