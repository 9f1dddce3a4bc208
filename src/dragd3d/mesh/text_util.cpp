#include "dragd3d/mesh/text_util.h"

#include <fstream>
#include <iterator>
#include <sstream>

#include "dragd3d/core/check.h"

namespace dragd3d::mesh_detail {

std::string read_file_bytes(const std::filesystem::path& path) {
  std::error_code ec;
  DRAGD3D_CHECK_AS(IoError, std::filesystem::exists(path, ec), "{}: no such file", path.string());
  DRAGD3D_CHECK_AS(IoError, !std::filesystem::is_directory(path, ec),
                   "{}: is a folder, expected a mesh file", path.string());
  std::ifstream in(path, std::ios::binary);
  DRAGD3D_CHECK_AS(IoError, in.good(), "{}: cannot open for reading", path.string());
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  DRAGD3D_CHECK_AS(IoError, !in.bad(), "{}: read error", path.string());
  return bytes;
}

bool parse_double(std::string_view tok, double& out) {
  if (tok.empty()) return false;
  bool negative = false;
  if (tok[0] == '+' || tok[0] == '-') {
    negative = tok[0] == '-';
    tok.remove_prefix(1);
    if (tok.empty() || tok[0] == '+' || tok[0] == '-') return false;
  }
  double v = 0.0;
  const auto [ptr, ec] = std::from_chars(tok.data(), tok.data() + tok.size(), v);
  if (ptr != tok.data() + tok.size()) return false;
  if (ec == std::errc::result_out_of_range) {
    // from_chars leaves v untouched here; strtod gives the IEEE answer (±inf or ±0).
    const std::string s(tok);
    v = std::strtod(s.c_str(), nullptr);
  } else if (ec != std::errc()) {
    return false;
  }
  out = negative ? -v : v;
  return true;
}

bool parse_long(std::string_view tok, long long& out) {
  if (!tok.empty() && tok[0] == '+') tok.remove_prefix(1);
  if (tok.empty()) return false;
  const auto [ptr, ec] = std::from_chars(tok.data(), tok.data() + tok.size(), out);
  return ec == std::errc() && ptr == tok.data() + tok.size();
}

std::string format_double(double x) {
  if (std::isnan(x)) return "nan";
  if (std::isinf(x)) return x > 0 ? "inf" : "-inf";
  char buf[64];
  const auto [ptr, ec] = std::to_chars(buf, buf + sizeof(buf), x);
  return std::string(buf, ptr);
}

void append_doubles(std::string& s, std::initializer_list<double> xs) {
  for (double x : xs) {
    s += ' ';
    if (!std::isfinite(x)) {
      s += format_double(x);
      continue;
    }
    char buf[64];
    const auto [ptr, ec] = std::to_chars(buf, buf + sizeof(buf), x);
    s.append(buf, ptr);
  }
}

void split_ws(std::string_view line, std::vector<std::string_view>& out) {
  out.clear();
  size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && (line[i] == ' ' || line[i] == '\t')) ++i;
    if (i >= line.size()) break;
    size_t j = i;
    while (j < line.size() && line[j] != ' ' && line[j] != '\t') ++j;
    out.push_back(line.substr(i, j - i));
    i = j;
  }
}

}  // namespace dragd3d::mesh_detail
