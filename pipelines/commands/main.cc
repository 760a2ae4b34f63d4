// `mvs2 COMMAND [options]`: the project's COLMAP-style command-line tool.
#include <cstring>
#include <exception>
#include <iostream>

#include <boost/program_options/errors.hpp>

#include "core/error.h"
#include "core/startup.h"
#include "pipelines/commands/command.h"

namespace {

void PrintUsage(std::ostream& out) {
  out << "MVS2: unsupervised multi-view stereo for COLMAP workspaces\n\nUsage: mvs2 COMMAND [options]\n"
      << "       mvs2 COMMAND --help\n\nCommands:\n";
  for (const mvs2::cli::Command& command : mvs2::cli::Commands()) {
    out << "  " << command.name << std::string(command.name.size() < 20 ? 20 - command.name.size() : 1, ' ')
        << command.summary << "\n";
  }
}

}  // namespace

int main(int argc, char** argv) {
  mvs2::InitProcess();
  if (argc < 2 || std::strcmp(argv[1], "help") == 0 || std::strcmp(argv[1], "--help") == 0 ||
      std::strcmp(argv[1], "-h") == 0) {
    PrintUsage(std::cout);
    return argc < 2 ? 1 : 0;
  }
  const std::string name = argv[1];
  for (const mvs2::cli::Command& command : mvs2::cli::Commands()) {
    if (command.name != name) continue;
    try {
      return command.run(argc - 1, argv + 1);
    } catch (const boost::program_options::error& e) {
      std::cerr << "error: mvs2 " << name << ": " << e.what() << " (see mvs2 " << name << " --help)" << std::endl;
      return 2;
    } catch (const std::exception& e) {
      std::cerr << "error: " << e.what() << std::endl;
      return 1;
    }
  }
  std::cerr << "error: unknown command '" << name << "'; run mvs2 help for the list" << std::endl;
  return 2;
}
