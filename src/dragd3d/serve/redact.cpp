#include "dragd3d/serve/redact.h"

#include <algorithm>

namespace dragd3d::serve {

namespace fs = std::filesystem;

Redactor::Redactor(fs::path root, const std::vector<fs::path>& hidden) {
  const auto add = [this](const fs::path& p, const std::string& as) {
    std::string s = p.lexically_normal().string();
    while (s.size() > 1 && s.back() == '/') s.pop_back();
    if (s.size() <= 1) return;  // "/" would hide every path
    replace_.emplace_back(s + "/", as.empty() ? "" : as + "/");
    replace_.emplace_back(s, as.empty() ? "." : as);
  };
  for (const fs::path& h : hidden) {
    add(h, "<model cache>");
    std::error_code ec;
    const fs::path real = fs::weakly_canonical(h, ec);
    if (!ec && real != h) add(real, "<model cache>");
  }
  add(root, "");
  std::stable_sort(replace_.begin(), replace_.end(),
                   [](const auto& a, const auto& b) { return a.first.size() > b.first.size(); });
}

std::string Redactor::operator()(std::string text) const {
  for (const auto& [from, to] : replace_)
    for (size_t p = 0; (p = text.find(from, p)) != std::string::npos; p += to.size()) text.replace(p, from.size(), to);
  return text;
}

}  // namespace dragd3d::serve
