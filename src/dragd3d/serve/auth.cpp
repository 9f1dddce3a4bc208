#include "dragd3d/serve/auth.h"

#include <sys/stat.h>

#include <cctype>
#include <fstream>
#include <random>

#include "dragd3d/core/check.h"

namespace dragd3d::serve {

std::string read_token_file(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  DRAGD3D_CHECK(in.good(), "--token-file = {}: cannot be read", path.string());
  std::string line;
  std::getline(in, line);
  const auto first = line.find_first_not_of(" \t\r\n");
  const auto last = line.find_last_not_of(" \t\r\n");
  const std::string token = first == std::string::npos ? "" : line.substr(first, last - first + 1);
  DRAGD3D_CHECK(token.size() >= 16, "--token-file = {}: the token on its first line has {} characters, expected at least 16",
                path.string(), token.size());
  for (char c : token)
    DRAGD3D_CHECK(c > ' ' && c < 127, "--token-file = {}: the token must be printable ASCII without spaces", path.string());
  return token;
}

std::string generate_token() {
  std::random_device rd;
  static constexpr char kHex[] = "0123456789abcdef";
  std::string t;
  for (int i = 0; i < 4; ++i) {
    uint32_t v = rd();
    for (int k = 0; k < 8; ++k, v >>= 4) t.push_back(kHex[v & 15u]);
  }
  return t;
}

bool token_matches(const std::string& candidate, const std::string& token) {
  // Length is not secret (the token's length is in the docs); the contents are compared in full.
  if (token.empty() || candidate.size() != token.size()) return false;
  unsigned diff = 0;
  for (size_t i = 0; i < token.size(); ++i)
    diff |= static_cast<unsigned char>(candidate[i]) ^ static_cast<unsigned char>(token[i]);
  return diff == 0;
}

bool bearer_token_matches(const std::string& authorization, const std::string& token) {
  static const std::string kScheme = "bearer";
  if (authorization.size() <= kScheme.size() || authorization[kScheme.size()] != ' ') return false;
  for (size_t i = 0; i < kScheme.size(); ++i)
    if (std::tolower(static_cast<unsigned char>(authorization[i])) != kScheme[i]) return false;
  const size_t start = authorization.find_first_not_of(' ', kScheme.size());
  return start != std::string::npos && token_matches(authorization.substr(start), token);
}

std::string token_file_warning(const std::filesystem::path& path) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0 || (st.st_mode & (S_IRWXG | S_IRWXO)) == 0) return "";
  return fmt::format("--token-file = {}: readable by group or others (mode {:04o}); chmod 600 {}", path.string(),
                     st.st_mode & 07777, path.string());
}

std::string token_cookie_name(int port) { return fmt::format("dragd3d_token_{}", port); }

std::string token_cookie(const std::string& cookie_header, const std::string& cookie_name) {
  const std::string name = cookie_name + "=";
  size_t pos = 0;
  while (pos < cookie_header.size()) {
    size_t end = cookie_header.find(';', pos);
    if (end == std::string::npos) end = cookie_header.size();
    size_t b = cookie_header.find_first_not_of(' ', pos);
    if (b != std::string::npos && b < end && cookie_header.compare(b, name.size(), name) == 0)
      return cookie_header.substr(b + name.size(), end - b - name.size());
    pos = end + 1;
  }
  return "";
}

}  // namespace dragd3d::serve
