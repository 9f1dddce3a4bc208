// Internal to mesh/: the file-reading and number-formatting helpers the readers and writers
// share (exact decimal parsing and shortest round-trip printing of doubles).
#pragma once

#include <charconv>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <initializer_list>
#include <string>
#include <string_view>
#include <vector>

namespace dragd3d::mesh_detail {

/// The whole file as bytes. \throw IoError "<file>: cannot open ..." when unreadable.
std::string read_file_bytes(const std::filesystem::path& path);

/// Parses one decimal number (optionally signed, "nan"/"inf" accepted) that spans `tok`
/// completely; correctly rounded. Out-of-range magnitudes become ±inf or ±0 as strtod does.
bool parse_double(std::string_view tok, double& out);

/// Parses a whole-token integer. Returns false on junk or overflow.
bool parse_long(std::string_view tok, long long& out);

/// Shortest decimal that reads back as exactly `x` ("nan", "inf", "-inf" for non-finite).
std::string format_double(double x);

/// Appends " x" for each x (shortest exact decimals).
void append_doubles(std::string& s, std::initializer_list<double> xs);

/// Splits `line` at spaces and tabs.
void split_ws(std::string_view line, std::vector<std::string_view>& out);

/// Calls f(line_number, line) for each line (\n, \r\n or \r endings), 1-based numbering.
template <class F>
void for_each_line(std::string_view text, F&& f) {
  size_t pos = 0;
  size_t line_no = 0;
  while (pos < text.size()) {
    size_t end = text.find_first_of("\r\n", pos);
    if (end == std::string_view::npos) end = text.size();
    ++line_no;
    f(line_no, text.substr(pos, end - pos));
    if (end < text.size() && text[end] == '\r' && end + 1 < text.size() && text[end + 1] == '\n')
      ++end;
    pos = end + 1;
  }
}

}  // namespace dragd3d::mesh_detail

#include "dragd3d/mesh/mesh.h"

namespace dragd3d::mesh_detail {

/// Copies each material's map_Kd texture next to an output in `out_dir` (same relative name
/// when it has no "..", else its file name; skipped when it already resolves there) and returns
/// the materials with map_Kd / map_Kd_path rewritten to the copies. \throw IoError.
std::vector<Material> place_textures(const std::vector<Material>& materials,
                                     const std::filesystem::path& out_dir);

}  // namespace dragd3d::mesh_detail
