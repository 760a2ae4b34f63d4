#include "pipelines/command.h"

#include <algorithm>

namespace mvs2 {
namespace cli {

std::vector<Command>& Commands() {
  static std::vector<Command> commands;
  return commands;
}

CommandRegistrar::CommandRegistrar(const std::string& name, const std::string& summary, CommandFn run) {
  std::vector<Command>& commands = Commands();
  commands.push_back({name, summary, std::move(run)});
  std::sort(commands.begin(), commands.end(), [](const Command& a, const Command& b) { return a.name < b.name; });
}

}  // namespace cli
}  // namespace mvs2
