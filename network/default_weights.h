// Where the network's default weights live when the user names none (`mvs2 patch_match_stereo` without
// --weights). Torch-free.
#pragma once

#include <string>
#include <vector>

namespace mvs2 {
namespace network {

// The places searched, in order: $MVS2_WEIGHTS when set (then only that), else <source dir>/models/mvs2_default.pt
// (the checkout this binary was built from), else <exe dir>/../share/mvs2/models/mvs2_default.pt (an install).
std::vector<std::string> DefaultWeightsCandidates();

// The first candidate that exists. Throws mvs2::Error naming every path tried and how to get weights
// (`mvs2 train`, docs/training/) when none does.
std::string DefaultWeightsPath();

}  // namespace network
}  // namespace mvs2
