#include "pipelines/commands/command.h"

#include <algorithm>
#include <iostream>

namespace mvs2 {
namespace cli {

std::vector<Command>& Commands() {
  static std::vector<Command> commands;
  return commands;
}

bool ParseCommandLine(int argc, char** argv, const std::string& usage,
                      boost::program_options::options_description& options, boost::program_options::variables_map& vm) {
  namespace po = boost::program_options;
  options.add_options()("help,h", "print this help");
  po::store(po::command_line_parser(argc, argv).options(options).run(), vm);
  if (vm.count("help")) {
    std::cout << usage << "\n\n" << options << std::endl;
    return false;
  }
  po::notify(vm);
  return true;
}

CommandRegistrar::CommandRegistrar(const std::string& name, const std::string& summary, CommandFn run) {
  std::vector<Command>& commands = Commands();
  commands.push_back({name, summary, std::move(run)});
  std::sort(commands.begin(), commands.end(), [](const Command& a, const Command& b) { return a.name < b.name; });
}

}  // namespace cli
}  // namespace mvs2
