// The `mvs2` command-line tool: COLMAP-style subcommands (`mvs2 model_converter --input_path ...`).
// Each subcommand lives in its own file, parses its options with Boost.Program_options and calls a typed
// function of a library that tests can call directly. A file registers its command with MVS2_COMMAND.
#pragma once

#include <functional>
#include <string>
#include <vector>

#include <boost/program_options.hpp>

namespace mvs2 {
namespace cli {

// argv[0] is the subcommand name; returns the exit code. Errors are thrown (mvs2::Error or a
// boost::program_options error) and reported by main as one line.
using CommandFn = std::function<int(int argc, char** argv)>;

struct Command {
  std::string name;
  std::string summary;
  CommandFn run;
};

// All registered commands, sorted by name.
std::vector<Command>& Commands();

// Adds --help to `options`, parses argv into `vm` and checks required options. Returns false, after printing
// `usage` and the options, when --help was given: the command then returns 0.
bool ParseCommandLine(int argc, char** argv, const std::string& usage,
                      boost::program_options::options_description& options, boost::program_options::variables_map& vm);

struct CommandRegistrar {
  CommandRegistrar(const std::string& name, const std::string& summary, CommandFn run);
};

}  // namespace cli
}  // namespace mvs2

#define MVS2_COMMAND_CONCAT_(a, b) a##b
#define MVS2_COMMAND_NAME_(line) MVS2_COMMAND_CONCAT_(mvs2_command_registrar_, line)
// MVS2_COMMAND("model_info", "print statistics of a sparse model", RunModelInfo);
#define MVS2_COMMAND(name, summary, fn) \
  static ::mvs2::cli::CommandRegistrar MVS2_COMMAND_NAME_(__LINE__)(name, summary, fn)
