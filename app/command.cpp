#include "command.h"

#include <unistd.h>

#include <algorithm>

#include "dragd3d/core/check.h"

namespace dragd3d::app {

namespace {
std::vector<std::pair<int, Setup>>& registry() {
  static std::vector<std::pair<int, Setup>> r;
  return r;
}
}  // namespace

Registrar::Registrar(int order, Setup setup) { registry().emplace_back(order, std::move(setup)); }

std::vector<Setup> registered_commands() {
  auto r = registry();
  std::stable_sort(r.begin(), r.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
  std::vector<Setup> out;
  for (auto& [order, setup] : r) out.push_back(setup);
  return out;
}

void check_output_folder(const std::filesystem::path& out) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (fs::exists(out, ec)) {
    DRAGD3D_CHECK_AS(IoError, fs::is_directory(out, ec), "output = {}: exists and is not a folder", out.string());
    DRAGD3D_CHECK_AS(IoError, ::access(out.c_str(), W_OK | X_OK) == 0, "output = {}: folder is not writable",
                     out.string());
    return;
  }
  fs::path p = fs::absolute(out).parent_path();
  while (!p.empty() && !fs::exists(p, ec)) p = p.parent_path();
  DRAGD3D_CHECK_AS(IoError, !p.empty() && fs::is_directory(p, ec) && ::access(p.c_str(), W_OK | X_OK) == 0,
                   "output = {}: cannot create the folder ({} is not a writable folder)", out.string(), p.string());
}

bool stdout_is_tty() { return ::isatty(STDOUT_FILENO) == 1; }

}  // namespace dragd3d::app
