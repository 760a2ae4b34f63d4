// The subcommands that run the network. They live in a second executable, `mvs2-network` (beside `mvs2`),
// because LibTorch takes about 1.5-2 s to load: `mvs2` itself stays torch-free, starts in a fraction of a
// second for every other command (model_info, stereo_fusion, synth, eval, ...), and hands these over by exec.
#pragma once

namespace mvs2 {
namespace cli {

struct NetworkCommandInfo {
  const char* name;
  const char* summary;
};

inline constexpr NetworkCommandInfo kPatchMatchStereoCommand = {
    "patch_match_stereo", "the network's depth maps for a dense workspace (COLMAP's patch_match_stereo, CPU or GPU)"};
inline constexpr NetworkCommandInfo kTrainCommand = {
    "train", "unsupervised training of the MVS2 network on COLMAP workspaces"};
inline constexpr NetworkCommandInfo kNetworkCommands[] = {kPatchMatchStereoCommand, kTrainCommand};

// The executable that holds them, in the directory of `mvs2`.
inline constexpr const char* kNetworkExecutable = "mvs2-network";

}  // namespace cli
}  // namespace mvs2
