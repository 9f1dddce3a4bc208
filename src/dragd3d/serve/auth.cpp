#include "dragd3d/serve/auth.h"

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

bool bearer_token_matches(const std::string& authorization, const std::string& token) {
  const std::string expected = "Bearer " + token;
  // Length is not secret (the token's length is in the docs); the contents are compared in full.
  if (token.empty() || authorization.size() != expected.size()) return false;
  unsigned diff = 0;
  for (size_t i = 0; i < expected.size(); ++i)
    diff |= static_cast<unsigned char>(authorization[i]) ^ static_cast<unsigned char>(expected[i]);
  return diff == 0;
}

}  // namespace dragd3d::serve
