// The fuzzed readers as plain functions over a file's bytes, shared by the libFuzzer targets (one per
// fuzz_*.cc), the seed writer (make_seeds.cc) and the regression test, so that a committed crash input goes
// through exactly the code the fuzzer ran.
//
// An entry point returns when the reader accepted the bytes and throws mvs2::Error when it rejected them;
// anything else (another exception, a crash, a sanitizer report, an allocation far beyond the input's size)
// is a bug in the reader.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace mvs2 {
namespace fuzz {

struct Target {
  const char* name;         // fuzz_NAME is the executable, regressions/NAME/ its committed inputs
  void (*run)(const std::string& bytes);
  size_t max_len;           // libFuzzer's -max_len: a few times the largest seed
  const char* covers;       // what it reads, for --help and the docs
};

// Every target, in the order scripts/fuzz.sh runs them.
const std::vector<Target>& Targets();
// Throws mvs2::Error for an unknown name.
const Target& FindTarget(const std::string& name);

// Body of LLVMFuzzerTestOneInput: runs the target on the bytes and swallows mvs2::Error.
int RunFuzzInput(const char* target, const uint8_t* data, size_t size);

// Seed inputs of a target, written by the project's own writers: (file name, bytes).
struct Seed {
  std::string name;
  std::string bytes;
};
std::vector<Seed> MakeSeeds(const std::string& target);

// Where the sparse-model targets' first byte says which file the rest of the input replaces.
constexpr const char* kSparseFiles[3] = {"cameras", "images", "points3D"};
// fused_ply input: the PLY, then optionally this line and the .vis file.
constexpr const char* kVisSeparator = "\n--vis--\n";

}  // namespace fuzz
}  // namespace mvs2
