// Shared helpers of the `dragd3d edit` end-to-end tests: shell quoting, reading outputs back, and
// running the binary.
#pragma once

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "support/fixtures.h"

namespace dragd3d::test {

/// `p` in single quotes for a shell command line (built by appending: GCC 12 warns falsely,
/// -Wrestrict, on `"'" + s + "'"`).
inline std::string quote(const std::filesystem::path& p) {
  std::string s = "'";
  s += p.string();
  s += '\'';
  return s;
}

/// The whole file as bytes ("" when unreadable).
inline std::string read_text(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

/// log.jsonl as one JSON object per line.
inline std::vector<nlohmann::json> read_log(const std::filesystem::path& p) {
  std::vector<nlohmann::json> lines;
  std::ifstream in(p);
  for (std::string line; std::getline(in, line);) lines.push_back(nlohmann::json::parse(line));
  return lines;
}

/// Runs `dragd3d edit ARGS` (stdout and stderr together).
inline CommandResult edit(const std::string& args) { return run_command(quote(dragd3d_binary()) + " edit " + args); }

}  // namespace dragd3d::test
