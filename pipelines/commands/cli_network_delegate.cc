// In the torch-free `mvs2`: the network's subcommands, handed over by exec to `mvs2-network` in the same
// directory (network_commands.h says why). The process keeps its PID, so exit codes and signals
// (SIGINT/SIGTERM to a training run) reach the real command unchanged.
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include "core/error.h"
#include "core/file_io.h"
#include "pipelines/commands/command.h"
#include "pipelines/commands/network_commands.h"

namespace fs = std::filesystem;

namespace mvs2 {
namespace cli {
namespace {

std::string NetworkExecutablePath() {
  const std::string dir = ExecutableDir();
  MVS2_CHECK(!dir.empty(), "mvs2: cannot find its own executable (/proc/self/exe)");
  return (fs::path(dir) / kNetworkExecutable).string();
}

int Delegate(int argc, char** argv) {
  const std::string path = NetworkExecutablePath();
  MVS2_CHECK(access(path.c_str(), X_OK) == 0,
             "mvs2 " << argv[0] << ": the network commands live in " << path << ", which is missing or not executable ("
                     << std::strerror(errno) << "); build the '" << kNetworkExecutable << "' target");
  std::vector<char*> args;
  args.push_back(const_cast<char*>(kNetworkExecutable));
  for (int i = 0; i < argc; ++i) args.push_back(argv[i]);
  args.push_back(nullptr);
  execv(path.c_str(), args.data());
  MVS2_THROW("mvs2 " << argv[0] << ": cannot run " << path << ": " << std::strerror(errno));
}

}  // namespace

MVS2_COMMAND(kPatchMatchStereoCommand.name, kPatchMatchStereoCommand.summary, Delegate);
MVS2_COMMAND(kTrainCommand.name, kTrainCommand.summary, Delegate);

}  // namespace cli
}  // namespace mvs2
