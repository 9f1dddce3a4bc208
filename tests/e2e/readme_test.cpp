// The README's code blocks cannot drift from the project: every command line of its ```sh blocks
// is checked against what it names: `dragd3d SUB --opt` (the subcommand's --help lists each
// option), scripts (exist, executable), CMake presets (configure and build presets exist; a
// build preset's targets exist in a tree configured from it), build folders (a preset's
// binaryDir), --target names (targets of this build), test labels (test modules), the package file name (the project's version), example files and the CGAL data archive, the Blender add-on's zip and package
// (holds data/meshes); the ```cmake block's dragd3d::<module> names are modules. A command this
// test does not know fails it, so a new kind of line needs a check here.
#include <gtest/gtest.h>

#include <algorithm>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <regex>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "support/fixtures.h"

namespace dragd3d {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;

std::string read_text(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

std::string quote(const std::string& s) { return "'" + s + "'"; }

struct CodeLine {
  int line;          // 1-based line number in README.md
  std::string lang;  // the block's info string ("sh", "cmake", "")
  std::string text;
};

std::vector<CodeLine> code_lines(const fs::path& readme) {
  std::ifstream in(readme);
  std::vector<CodeLine> out;
  std::string line, lang;
  bool inside = false;
  for (int n = 1; std::getline(in, line); ++n) {
    if (line.rfind("```", 0) == 0) {
      inside = !inside;
      lang = inside ? line.substr(3) : "";
      continue;
    }
    if (inside) out.push_back({n, lang, line});
  }
  EXPECT_FALSE(inside) << "README.md: a code block is not closed";
  return out;
}

// The commands of one shell line: its comment dropped, sub-shell parentheses removed, split at &&.
std::vector<std::vector<std::string>> commands_of(const std::string& line, std::string& comment) {
  std::string code = line;
  comment.clear();
  for (size_t i = 0; i < code.size(); ++i)
    if (code[i] == '#' && (i == 0 || code[i - 1] == ' ')) {
      comment = code.substr(i + 1);
      code = code.substr(0, i);
      break;
    }
  std::replace(code.begin(), code.end(), '(', ' ');
  std::replace(code.begin(), code.end(), ')', ' ');
  std::vector<std::vector<std::string>> cmds(1);
  std::istringstream in(code);
  for (std::string tok; in >> tok;) {
    if (tok == "&&") {
      cmds.emplace_back();
    } else {
      cmds.back().push_back(tok);
    }
  }
  cmds.erase(std::remove_if(cmds.begin(), cmds.end(), [](const auto& c) { return c.empty(); }), cmds.end());
  return cmds;
}

std::string value_after(const std::vector<std::string>& cmd, const std::string& flag) {
  const auto it = std::find(cmd.begin(), cmd.end(), flag);
  return it != cmd.end() && it + 1 != cmd.end() ? *(it + 1) : std::string();
}

class Readme : public ::testing::Test {
 protected:
  void SetUp() override {
    src_ = test::source_dir();
    build_ = test::dragd3d_binary().parent_path().parent_path();
    presets_ = json::parse(read_text(src_ / "CMakePresets.json"));
    for (const json& p : presets_["configurePresets"]) {
      configure_presets_.insert(p["name"].get<std::string>());
      std::string dir = p.value("binaryDir", "");
      const std::string prefix = "${sourceDir}/";
      if (dir.rfind(prefix, 0) == 0) binary_dirs_.insert(dir.substr(prefix.size()));
    }
    for (const json& p : presets_.value("buildPresets", json::array())) build_presets_[p["name"]] = p;
  }

  // Targets of a configured tree (Ninja).
  static std::set<std::string> targets_of(const fs::path& tree) {
    const auto r = test::run_command("ninja -C " + quote(tree.string()) + " -t targets all");
    EXPECT_EQ(r.exit_code, 0) << r.out;
    std::set<std::string> t;
    std::istringstream in(r.out);
    for (std::string line; std::getline(in, line);) t.insert(line.substr(0, line.find(':')));
    return t;
  }

  const std::set<std::string>& build_targets() {
    if (targets_.empty()) targets_ = targets_of(build_);
    return targets_;
  }

  // The targets of a build preset, each checked in a tree configured from its configure preset
  // (a temporary folder; skipped with a note when its compiler is not installed).
  void check_build_preset(const std::string& where, const std::string& name) {
    ASSERT_TRUE(build_presets_.count(name)) << where << ": no build preset '" << name << "' in CMakePresets.json";
    const json& bp = build_presets_[name];
    const std::string configure = bp.value("configurePreset", "");
    EXPECT_TRUE(configure_presets_.count(configure)) << where << ": build preset '" << name
                                                     << "' names configure preset '" << configure << "'";
    std::vector<std::string> targets;
    for (const json& t : bp.value("targets", json::array())) targets.push_back(t.get<std::string>());
    if (targets.empty()) return;
    for (const json& p : presets_["configurePresets"]) {
      if (p["name"] != configure) continue;
      const std::string cxx = p.value("cacheVariables", json::object()).value("CMAKE_CXX_COMPILER", "");
      if (!cxx.empty() && test::run_command("command -v " + cxx).exit_code != 0) {
        std::cout << "note: " << where << ": " << cxx << " not installed; the targets of preset '" << name
                  << "' are not checked\n";
        return;
      }
    }
    const fs::path tree = test::temp_dir("readme_preset_" + name);
    const auto r = test::run_command("cd " + quote(src_.string()) + " && cmake --preset " + configure + " -B " +
                                     quote(tree.string()) + " 2>&1");
    ASSERT_EQ(r.exit_code, 0) << where << ": cmake --preset " << configure << " fails:\n" << r.out;
    const std::set<std::string> have = targets_of(tree);
    for (const std::string& t : targets)
      EXPECT_TRUE(have.count(t)) << where << ": build preset '" << name << "' builds target '" << t
                                 << "', which a tree configured with --preset " << configure << " lacks";
  }

  void check_dragd3d(const std::string& where, const std::vector<std::string>& cmd) {
    ASSERT_GE(cmd.size(), 2u) << where;
    const std::string bin = quote(test::dragd3d_binary().string());
    if (cmd[1] == "--version") {
      const auto r = test::run_command(bin + " --version 2>&1");
      EXPECT_EQ(r.exit_code, 0) << where << ": " << r.out;
      return;
    }
    const auto r = test::run_command(bin + " " + cmd[1] + " --help 2>&1");
    ASSERT_EQ(r.exit_code, 0) << where << ": dragd3d has no subcommand '" << cmd[1] << "':\n" << r.out;
    const std::regex opt("--[a-z][a-z0-9-]*");
    for (size_t i = 2; i < cmd.size(); ++i) {
      for (auto it = std::sregex_iterator(cmd[i].begin(), cmd[i].end(), opt); it != std::sregex_iterator(); ++it) {
        const std::string o = it->str();
        const std::regex listed("(^|[\\s,])" + o + "([\\s,=]|$)");
        EXPECT_TRUE(std::regex_search(r.out, listed))
            << where << ": dragd3d " << cmd[1] << " has no option " << o << " (its --help:\n" << r.out << ")";
      }
      if (cmd[i].rfind("examples/", 0) == 0) {
        EXPECT_TRUE(fs::is_regular_file(src_ / cmd[i])) << where << ": " << cmd[i] << " does not exist";
      }
    }
  }

  void check_cmake(const std::string& where, const std::vector<std::string>& cmd) {
    const auto build = std::find(cmd.begin(), cmd.end(), "--build");
    const auto install = std::find(cmd.begin(), cmd.end(), "--install");
    if (build != cmd.end()) {
      if (const std::string p = value_after(cmd, "--preset"); !p.empty()) {
        check_build_preset(where, p);
      } else {
        const std::string dir = value_after(cmd, "--build");
        EXPECT_TRUE(binary_dirs_.count(dir)) << where << ": '" << dir << "' is no configure preset's binaryDir";
      }
      if (const std::string t = value_after(cmd, "--target"); !t.empty()) {
        EXPECT_TRUE(build_targets().count(t)) << where << ": no target '" << t << "' in this build";
      }
    } else if (install != cmd.end()) {
      EXPECT_TRUE(binary_dirs_.count(value_after(cmd, "--install"))) << where;
    } else {
      const std::string p = value_after(cmd, "--preset");
      EXPECT_TRUE(configure_presets_.count(p)) << where << ": no configure preset '" << p << "'";
    }
  }

  // Labels are the test modules' names (tests/CMakeLists.txt: dragd3d_test_module(NAME ...),
  // each test labelled NAME), the labels given there to single tests, and "package".
  void check_labels(const std::string& where, const std::vector<std::string>& labels) {
    std::set<std::string> known{"package"};
    std::string cm = read_text(src_ / "tests/CMakeLists.txt");
    for (const fs::directory_entry& e : fs::directory_iterator(src_ / "tests"))  // tests/blender/CMakeLists.txt, ...
      if (fs::is_regular_file(e.path() / "CMakeLists.txt")) {
        cm += '\n';  // two appends, not "\n" + text: GCC 12 warns (-Wrestrict) on that one falsely
        cm += read_text(e.path() / "CMakeLists.txt");
      }
    const std::regex re("\\ndragd3d_test_module\\(([a-z0-9_]+)");
    for (auto it = std::sregex_iterator(cm.begin(), cm.end(), re); it != std::sregex_iterator(); ++it)
      if (fs::is_directory(src_ / "tests" / (*it)[1].str())) known.insert((*it)[1].str());
    // ... and the labels tests/CMakeLists.txt (and its subfolders') give single tests (e.g. web:
    // the browser test).
    const std::regex single("LABELS \"?([a-z0-9_;]+)");  // one label, or a "a;b" list
    for (auto it = std::sregex_iterator(cm.begin(), cm.end(), single); it != std::sregex_iterator(); ++it) {
      std::stringstream list((*it)[1].str());
      for (std::string l; std::getline(list, l, ';');) known.insert(l);
    }
    EXPECT_GE(known.size(), 5u);
    for (const std::string& l : labels) EXPECT_TRUE(known.count(l)) << where << ": no test module (label) '" << l << "'";
  }

  fs::path src_, build_;
  json presets_;
  std::set<std::string> configure_presets_, binary_dirs_, targets_;
  std::map<std::string, json> build_presets_;
};

TEST_F(Readme, EveryCommandOfItsCodeBlocksNamesWhatExists) {
  const fs::path readme = src_ / "README.md";
  ASSERT_TRUE(fs::is_regular_file(readme));
  const std::string version = [&] {
    std::smatch m;
    const std::string cm = read_text(src_ / "CMakeLists.txt");
    EXPECT_TRUE(std::regex_search(cm, m, std::regex("project\\(dragd3d VERSION ([0-9.]+)")));
    return m[1].str();
  }();
  int commands = 0;
  for (const CodeLine& cl : code_lines(readme)) {
    const std::string where = "README.md:" + std::to_string(cl.line) + " `" + cl.text + "`";
    if (cl.lang == "cmake") {
      const std::regex mod("dragd3d::([a-z_]+)");
      for (auto it = std::sregex_iterator(cl.text.begin(), cl.text.end(), mod); it != std::sregex_iterator(); ++it)
        EXPECT_TRUE(fs::is_directory(src_ / "src/dragd3d" / (*it)[1].str())) << where << ": no module " << (*it)[1];
      const std::regex more("::([a-z_]+)");
      std::string comment = cl.text.substr(std::min(cl.text.size(), cl.text.find('#')));
      for (auto it = std::sregex_iterator(comment.begin(), comment.end(), more); it != std::sregex_iterator(); ++it)
        EXPECT_TRUE(fs::is_directory(src_ / "src/dragd3d" / (*it)[1].str())) << where << ": no module " << (*it)[1];
      continue;
    }
    if (cl.lang != "sh") continue;  // the layout block is prose
    std::string comment;
    for (const std::vector<std::string>& cmd : commands_of(cl.text, comment)) {
      ++commands;
      const std::string& c = cmd[0];
      if (c.rfind("scripts/", 0) == 0) {
        const fs::path p = src_ / c;
        EXPECT_TRUE(fs::is_regular_file(p)) << where << ": " << c << " does not exist";
        EXPECT_NE(fs::status(p).permissions() & fs::perms::owner_exec, fs::perms::none) << where << ": not executable";
      } else if (c == "dragd3d" || c == "build/app/dragd3d") {
        check_dragd3d(where, cmd);
      } else if (c == "cmake") {
        check_cmake(where, cmd);
      } else if (c == "ctest") {
        EXPECT_TRUE(binary_dirs_.count(value_after(cmd, "--test-dir"))) << where;
        if (const std::string l = value_after(cmd, "-L"); !l.empty()) check_labels(where, {l});
        // "(labels: core mesh ...)" in the comment: each has tests.
        if (const size_t at = comment.find("labels:"); at != std::string::npos) {
          std::istringstream in(comment.substr(at + 7, comment.find(')', at) - at - 7));
          std::vector<std::string> labels;
          for (std::string l; in >> l;) labels.push_back(l);
          EXPECT_GE(labels.size(), 3u) << where;
          check_labels(where, labels);
        }
      } else if (c == "cd" || c == "mkdir") {
        // cd build: a preset's folder; mkdir: nothing to check.
        if (c == "cd") { EXPECT_TRUE(binary_dirs_.count(cmd.at(1))) << where; }
      } else if (c == "blender") {
        // Installs and enables the add-on: the zip the build makes (under a build folder), the
        // package in blender/ it holds.
        std::smatch m;
        ASSERT_TRUE(std::regex_search(cl.text, m, std::regex("filepath='([^']+)'"))) << where << ": no filepath='...'";
        const fs::path zip = m[1].str();
        EXPECT_TRUE(binary_dirs_.count(zip.begin()->string())) << where << ": " << zip << " is not under a build folder";
        EXPECT_EQ(zip.lexically_relative(*zip.begin()).generic_string(), "blender/dragd3d_blender.zip") << where;
        EXPECT_TRUE(build_targets().count("dragd3d_blender_zip")) << where << ": no target dragd3d_blender_zip";
        ASSERT_TRUE(std::regex_search(cl.text, m, std::regex("module='([^']+)'"))) << where << ": no module='...'";
        EXPECT_TRUE(fs::is_regular_file(src_ / "blender" / m[1].str() / "__init__.py")) << where << ": no add-on " << m[1];
      } else if (c == "cpack") {
        EXPECT_EQ(value_after(cmd, "-G"), "DEB") << where;
      } else if (c == "sudo" || c == "apt") {
        for (const std::string& t : cmd)
          if (t.size() > 4 && t.substr(t.size() - 4) == ".deb") {
            EXPECT_NE(t.find("_" + version + "_"), std::string::npos) << where << ": the project's version is " << version;
          }
      } else if (c == "cp") {
        EXPECT_TRUE(fs::is_directory(src_ / fs::path(cmd.at(cmd.size() - 2)).filename())) << where;
      } else if (c == "tar") {
        const std::string archive = value_after(cmd, "-xzf");
        ASSERT_FALSE(archive.empty()) << where;
        if (!fs::exists(archive)) {
          std::cout << "note: " << where << ": " << archive << " not installed here; not checked\n";
          continue;
        }
        const std::string member = cmd.back();
        const auto r = test::run_command("tar -tzf " + quote(archive) + " | grep -c '^" + member + "/'");
        EXPECT_EQ(r.exit_code, 0) << where << ": " << archive << " has no " << member << "/";
      } else {
        ADD_FAILURE() << where << ": the README runs `" << c << "`, which this test does not check (add a check)";
      }
    }
  }
  EXPECT_GE(commands, 15);
}

}  // namespace
}  // namespace dragd3d
