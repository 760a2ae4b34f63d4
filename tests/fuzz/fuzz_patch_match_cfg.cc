// libFuzzer target 'patch_match_cfg': see Targets() in targets.cc for what it reads, README.md for how to run it.
#include "tests/fuzz/targets.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  return mvs2::fuzz::RunFuzzInput("patch_match_cfg", data, size);
}
