// make_seeds OUT_DIR: the seed corpus of every fuzz target, OUT_DIR/NAME/SEED, written by the project's own
// writers (targets.cc, MakeSeeds). Generated at run time, never committed. With --list: the targets, their
// -max_len and what they cover, one per line.
#include <filesystem>
#include <iostream>
#include <string>

#include "core/error.h"
#include "core/file_io.h"
#include "tests/fuzz/targets.h"

namespace fs = std::filesystem;

int main(int argc, char** argv) {
  try {
    const std::string arg = argc == 2 ? argv[1] : "";
    MVS2_CHECK(!arg.empty() && arg[0] != '-' || arg == "--list", "usage: make_seeds OUT_DIR | make_seeds --list");
    for (const mvs2::fuzz::Target& target : mvs2::fuzz::Targets()) {
      if (arg == "--list") {
        std::cout << target.name << ' ' << target.max_len << ' ' << target.covers << '\n';
        continue;
      }
      const fs::path dir = fs::path(arg) / target.name;
      fs::create_directories(dir);
      const std::vector<mvs2::fuzz::Seed> seeds = mvs2::fuzz::MakeSeeds(target.name);
      for (const mvs2::fuzz::Seed& seed : seeds) {
        MVS2_CHECK(seed.bytes.size() <= target.max_len, target.name << ": seed " << seed.name << " has "
                                                                    << seed.bytes.size() << " bytes, over -max_len "
                                                                    << target.max_len);
        mvs2::WriteFileAtomic((dir / seed.name).string(), [&](std::ostream& out) { out << seed.bytes; });
      }
      std::cout << target.name << ": " << seeds.size() << " seeds in " << dir.string() << '\n';
    }
    return 0;
  } catch (const std::exception& e) {
    std::cerr << "make_seeds: " << e.what() << std::endl;
    return 1;
  }
}
