// The layers as drawn in docs/ARCHITECTURE.md against the includes of the code: every `#include "ROOM/..."`
// that crosses from one room (a folder that is one CMake target) into another must be an arrow of the picture,
// every arrow of the picture must be used by some include, the picture has no cycle, and the README of each
// room of pipelines/ says what it may include in the picture's words. A lower layer that includes a higher one
// fails here, and so does a picture that no longer matches the code.
#include <algorithm>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <regex>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "core/file_io.h"
#include "core/strings.h"
#include "tests/test_util.h"

namespace fs = std::filesystem;

namespace mvs2 {
namespace {

// room -> the rooms it may include.
using Arrows = std::map<std::string, std::set<std::string>>;

std::string Trim(const std::string& text) {
  const size_t first = text.find_first_not_of(" \t`");
  if (first == std::string::npos) return "";
  const size_t last = text.find_last_not_of(" \t`.");
  return text.substr(first, last - first + 1);
}

// A comma-separated list of rooms; "(...)" asides are dropped.
std::set<std::string> ParseRoomList(std::string text) {
  text = std::regex_replace(text, std::regex("\\([^)]*\\)"), "");
  std::set<std::string> rooms;
  for (const std::string& item : SplitString(text, ',')) {
    const std::string room = Trim(item);
    if (!room.empty()) rooms.insert(room);
  }
  return rooms;
}

// The fenced block after the line `<!-- arrows: NAME -->`: one "ROOM -> A, B" line per room.
Arrows ParseArrows(const std::string& markdown, const std::string& name, std::vector<std::string>* errors) {
  Arrows arrows;
  const std::string marker = "<!-- arrows: " + name + " -->";
  const size_t at = markdown.find(marker);
  if (at == std::string::npos) {
    errors->push_back("docs/ARCHITECTURE.md has no '" + marker + "' block");
    return arrows;
  }
  std::istringstream in(markdown.substr(at + marker.size()));
  std::string line;
  bool inside = false;
  while (std::getline(in, line)) {
    if (line.rfind("```", 0) == 0) {
      if (inside) break;
      inside = true;
      continue;
    }
    if (!inside || Trim(line).empty()) continue;
    const size_t arrow = line.find("->");
    if (arrow == std::string::npos) {
      errors->push_back("docs/ARCHITECTURE.md, block " + name + ": '" + line + "' has no '->'");
      continue;
    }
    arrows[Trim(line.substr(0, arrow))] = ParseRoomList(line.substr(arrow + 2));
  }
  return arrows;
}

bool IsTestFile(const fs::path& path) {
  const std::string name = path.filename().string();
  return (name.size() > 8 && name.compare(name.size() - 8, 8, "_test.cc") == 0) || path.stem() == "testing";
}

// The room of a project path: the longest room that is a folder prefix of it; "" when none is.
std::string RoomOf(const std::string& path, const std::set<std::string>& rooms) {
  std::string best;
  for (const std::string& room : rooms) {
    if (path.rfind(room + "/", 0) == 0 && room.size() > best.size()) best = room;
  }
  return best;
}

struct Include {
  std::string file;     // project path of the including file
  std::string target;   // what it includes
  bool from_test = false;
};

std::vector<Include> ProjectIncludes(const std::string& root, const std::set<std::string>& rooms) {
  static const std::regex kInclude("^\\s*#\\s*include\\s*\"([^\"]+)\"");
  std::vector<Include> includes;
  std::set<std::string> top;
  for (const std::string& room : rooms) top.insert(room.substr(0, room.find('/')));
  for (const std::string& folder : top) {
    if (!fs::is_directory(fs::path(root) / folder)) continue;
    for (const std::string& relative : ListFilesRecursive((fs::path(root) / folder).string())) {
      const fs::path file = fs::path(folder) / relative;
      const std::string ext = file.extension().string();
      if (ext != ".h" && ext != ".cc") continue;
      std::ifstream in(fs::path(root) / file);
      std::string line;
      std::smatch match;
      while (std::getline(in, line)) {
        if (std::regex_search(line, match, kInclude)) {
          includes.push_back({file.generic_string(), match[1].str(), IsTestFile(file)});
        }
      }
    }
  }
  return includes;
}

// A cycle of `arrows` as "a -> b -> a", or "" when there is none.
std::string FindCycle(const Arrows& arrows) {
  std::map<std::string, int> state;  // 0 new, 1 on the path, 2 done
  std::vector<std::string> path;
  std::string cycle;
  std::function<bool(const std::string&)> visit = [&](const std::string& room) {
    state[room] = 1;
    path.push_back(room);
    const auto it = arrows.find(room);
    if (it != arrows.end()) {
      for (const std::string& next : it->second) {
        if (state[next] == 1) {
          const auto start = std::find(path.begin(), path.end(), next);
          cycle = JoinStrings(std::vector<std::string>(start, path.end()), " -> ") + " -> " + next;
          return true;
        }
        if (state[next] == 0 && visit(next)) return true;
      }
    }
    path.pop_back();
    state[room] = 2;
    return false;
  };
  for (const auto& entry : arrows) {
    if (state[entry.first] == 0 && visit(entry.first)) return cycle;
  }
  return "";
}

// Everything that does not match between the picture (`code` arrows for the code, `tests` for what the tests
// of a room may use on top) and the includes under `root`.
std::vector<std::string> CheckLayering(const std::string& root, const Arrows& code, const Arrows& tests) {
  std::vector<std::string> errors;
  std::set<std::string> rooms;
  for (const auto& entry : code) rooms.insert(entry.first);
  for (const Arrows* arrows : {&code, &tests}) {
    for (const auto& entry : *arrows) {
      if (rooms.count(entry.first) == 0) errors.push_back("the tests' arrows name '" + entry.first + "', not a room");
      for (const std::string& to : entry.second) {
        if (rooms.count(to) == 0) errors.push_back("arrow " + entry.first + " -> " + to + ": '" + to + "' is not a room");
      }
    }
  }
  // The code's arrows are the targets' links: no cycle. A room's tests are targets of their own that nothing
  // depends on, so their arrows cannot close one.
  const std::string cycle = FindCycle(code);
  if (!cycle.empty()) errors.push_back("the arrows have a cycle: " + cycle);

  // Each room of pipelines/ is drawn; pipelines/ itself holds rooms only.
  const fs::path pipelines = fs::path(root) / "pipelines";
  if (fs::is_directory(pipelines)) {
    for (const auto& entry : fs::directory_iterator(pipelines)) {
      const std::string name = "pipelines/" + entry.path().filename().string();
      if (entry.is_directory() && rooms.count(name) == 0) errors.push_back(name + "/ is a folder but not a room of the picture");
      const std::string ext = entry.path().extension().string();
      if (entry.is_regular_file() && (ext == ".h" || ext == ".cc")) {
        errors.push_back(name + " lies in pipelines/ itself: code belongs to one of its rooms");
      }
    }
  }

  Arrows used_code, used_tests;
  for (const Include& include : ProjectIncludes(root, rooms)) {
    const std::string from = RoomOf(include.file, rooms);
    const std::string to = RoomOf(include.target, rooms);
    if (to.empty()) {
      if (fs::exists(fs::path(root) / include.target)) {
        errors.push_back(include.file + " includes " + include.target + ", which is in no room of the picture");
      }
      continue;  // a system header written with quotes
    }
    if (to == from) continue;
    const bool in_code = code.count(from) && code.at(from).count(to);
    const bool in_tests = include.from_test && tests.count(from) && tests.at(from).count(to);
    if (in_code) {
      (include.from_test ? used_tests : used_code)[from].insert(to);
    } else if (in_tests) {
      used_tests[from].insert(to);
    } else {
      errors.push_back(include.file + " includes " + include.target + ", but " + from + " -> " + to +
                       (include.from_test ? " is not an arrow of its code or its tests" : " is not an arrow") +
                       " in docs/ARCHITECTURE.md");
    }
  }
  for (const auto& entry : code) {
    for (const std::string& to : entry.second) {
      if (!used_code[entry.first].count(to)) {
        errors.push_back("arrow " + entry.first + " -> " + to + " is drawn, but no code of " + entry.first +
                         " includes " + to);
      }
    }
  }
  for (const auto& entry : tests) {
    for (const std::string& to : entry.second) {
      if (code.count(entry.first) && code.at(entry.first).count(to)) {
        errors.push_back("tests' arrow " + entry.first + " -> " + to + " is already an arrow of the code");
      } else if (!used_tests[entry.first].count(to)) {
        errors.push_back("tests' arrow " + entry.first + " -> " + to + " is drawn, but no test of " + entry.first +
                         " includes " + to);
      }
    }
  }
  // The rooms' READMEs say what each may include, in the picture's words.
  for (const std::string& room : rooms) {
    if (room.rfind("pipelines/", 0) != 0) continue;
    const fs::path readme = fs::path(root) / room / "README.md";
    if (!fs::is_regular_file(readme)) {
      errors.push_back(room + "/README.md is missing (what the room owns and what it may include)");
      continue;
    }
    std::istringstream in(ReadFile(readme.string()));
    std::string line;
    bool found = false;
    while (std::getline(in, line)) {
      if (line.rfind("May include:", 0) != 0) continue;
      found = true;
      const std::set<std::string> listed = ParseRoomList(line.substr(12));
      if (listed != code.at(room)) {
        errors.push_back(room + "/README.md says 'May include: " + JoinStrings({listed.begin(), listed.end()}, ", ") +
                         "', the picture draws " + JoinStrings({code.at(room).begin(), code.at(room).end()}, ", "));
      }
    }
    if (!found) errors.push_back(room + "/README.md has no 'May include:' line");
  }
  return errors;
}

TEST(Layering, IncludesFollowTheArrowsOfArchitectureMd) {
  const std::string root = test::SourceDir();
  std::vector<std::string> errors;
  const std::string markdown = ReadFile(root + "/docs/ARCHITECTURE.md");
  const Arrows code = ParseArrows(markdown, "code", &errors);
  const Arrows tests = ParseArrows(markdown, "tests", &errors);
  ASSERT_TRUE(errors.empty()) << JoinStrings(errors, "\n");
  ASSERT_GE(code.size(), 10u) << "the picture lost its rooms";
  ASSERT_TRUE(code.count("pipelines/commands") && code.count("core"));
  errors = CheckLayering(root, code, tests);
  EXPECT_TRUE(errors.empty()) << errors.size() << " problem(s):\n" << JoinStrings(errors, "\n");
}

// The checker on a small tree of its own: each kind of problem is found.
class LayeringChecker : public ::testing::Test {
 protected:
  void Write(const std::string& path, const std::string& text) {
    CreateDirectories((fs::path(dir_.path()) / path).parent_path().string());
    WriteTextFileAtomic(dir_ / path, text);
  }
  void SetUp() override {
    Write("core/a.h", "#include <vector>\n");
    Write("core/a_test.cc", "#include \"core/a.h\"\n#include \"tests/util.h\"\n");
    Write("tests/util.h", "#include \"core/a.h\"\n");
    Write("pipelines/low/low.h", "#include \"core/a.h\"\n");
    Write("pipelines/low/README.md", "May include: `core`.\n");
    Write("pipelines/high/high.cc", "#include \"pipelines/low/low.h\"\n#include \"core/a.h\"\n");
    Write("pipelines/high/README.md", "Owns the top.\nMay include: `pipelines/low`, `core`.\n");
    code_ = {{"core", {}}, {"tests", {"core"}}, {"pipelines/low", {"core"}}, {"pipelines/high", {"pipelines/low", "core"}}};
    tests_ = {{"core", {"tests"}}};
  }
  std::vector<std::string> Check() { return CheckLayering(dir_.path(), code_, tests_); }
  static bool Has(const std::vector<std::string>& errors, const std::string& what) {
    return std::any_of(errors.begin(), errors.end(), [&](const std::string& e) { return e.find(what) != std::string::npos; });
  }

  test::TempDir dir_;
  Arrows code_, tests_;
};

TEST_F(LayeringChecker, AcceptsATreeThatMatchesItsPicture) {
  const std::vector<std::string> errors = Check();
  EXPECT_TRUE(errors.empty()) << JoinStrings(errors, "\n");
}

TEST_F(LayeringChecker, FindsALowerRoomIncludingAHigherOne) {
  Write("pipelines/low/low.cc", "#include \"pipelines/high/high.h\"\n");
  EXPECT_TRUE(Has(Check(), "pipelines/low/low.cc includes pipelines/high/high.h, but pipelines/low -> pipelines/high"));
}

TEST_F(LayeringChecker, FindsATestIncludeOutsideItsArrows) {
  Write("pipelines/low/low_test.cc", "#include \"tests/util.h\"\n");
  EXPECT_TRUE(Has(Check(), "is not an arrow of its code or its tests"));
}

TEST_F(LayeringChecker, FindsAnArrowNoIncludeUses) {
  code_["pipelines/high"].insert("tests");
  EXPECT_TRUE(Has(Check(), "arrow pipelines/high -> tests is drawn, but no code"));
}

TEST_F(LayeringChecker, FindsACycle) {
  code_["core"].insert("pipelines/high");
  EXPECT_TRUE(Has(Check(), "cycle"));
}

TEST_F(LayeringChecker, FindsCodeOutsideTheRoomsAndUndrawnFolders) {
  Write("pipelines/loose.cc", "\n");
  Write("pipelines/attic/old.cc", "\n");
  const std::vector<std::string> errors = Check();
  EXPECT_TRUE(Has(errors, "pipelines/loose.cc lies in pipelines/ itself"));
  EXPECT_TRUE(Has(errors, "pipelines/attic/ is a folder but not a room"));
}

TEST_F(LayeringChecker, FindsAReadmeThatDisagreesWithThePicture) {
  Write("pipelines/low/README.md", "May include: `core`, `pipelines/high`.\n");
  EXPECT_TRUE(Has(Check(), "pipelines/low/README.md says"));
}

TEST(LayeringPicture, ParsesArrowsAndAsides) {
  std::vector<std::string> errors;
  const Arrows arrows = ParseArrows(
      "text\n<!-- arrows: code -->\n```\ncore -> (Eigen only)\nfusion   -> core (PCL private)\nx -> a, b\n```\n",
      "code", &errors);
  EXPECT_TRUE(errors.empty());
  EXPECT_EQ(arrows.at("core"), std::set<std::string>{});
  EXPECT_EQ(arrows.at("fusion"), std::set<std::string>{"core"});
  EXPECT_EQ(arrows.at("x"), (std::set<std::string>{"a", "b"}));
  ParseArrows("no block", "tests", &errors);
  EXPECT_EQ(errors.size(), 1u);
}

}  // namespace
}  // namespace mvs2
