// libFuzzer target 'dense_map': see Targets() in targets.cc for what it reads, README.md for how to run it.
#include "tests/fuzz/targets.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  return mvs2::fuzz::RunFuzzInput("dense_map", data, size);
}
