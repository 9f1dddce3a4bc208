#include "support/fixtures.h"

#include <algorithm>
#include <array>
#include <cstdio>
#include <memory>
#include <sys/wait.h>
#include <unistd.h>

namespace dragd3d::test {

namespace fs = std::filesystem;

fs::path shared_dir() {
  fs::path p = DRAGD3D_SHARED_DIR;
  return fs::exists(p) ? fs::weakly_canonical(p) : fs::path();
}

fs::path golden_sd_dir() {
  const fs::path s = shared_dir();
  return s.empty() ? fs::path() : s / "golden" / "sd";
}

fs::path cgal_mesh_dir() {
  fs::path p = fs::path(DRAGD3D_DATA_DIR) / "cgal" / "meshes";
  return fs::exists(p) ? p : fs::path();
}

fs::path dragd3d_binary() { return DRAGD3D_BINARY; }
fs::path source_dir() { return DRAGD3D_SOURCE_DIR; }

namespace {
std::vector<fs::path>& made_temp_dirs() {
  static std::vector<fs::path> dirs;
  return dirs;
}
}  // namespace

fs::path temp_dir(const std::string& name) {
  fs::path p = fs::temp_directory_path() / ("dragd3d-test-" + name + "-" + std::to_string(::getpid()));
  fs::remove_all(p);
  fs::create_directories(p);
  auto& made = made_temp_dirs();
  if (std::find(made.begin(), made.end(), p) == made.end()) made.push_back(p);
  return p;
}

size_t remove_temp_dirs() {
  auto& made = made_temp_dirs();
  const size_t n = made.size();
  std::error_code ec;  // a folder a test already removed, or one still busy, is not an error here
  for (const auto& p : made) fs::remove_all(p, ec);
  made.clear();
  return n;
}

std::vector<std::string> cgal_property_meshes() {
  return {"elephant.off", "armadillo.off", "bunny00.off", "camel.off", "cow.off", "ChineseDragon-10kv.off"};
}

CommandResult run_command(const std::string& command_line) {
  CommandResult r;
  std::unique_ptr<FILE, int (*)(FILE*)> pipe(::popen((command_line + " 2>&1").c_str(), "r"), ::pclose);
  if (!pipe) return {127, "popen failed"};
  std::array<char, 4096> buf{};
  size_t n;
  while ((n = std::fread(buf.data(), 1, buf.size(), pipe.get())) > 0) r.out.append(buf.data(), n);
  const int status = ::pclose(pipe.release());
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  return r;
}

}  // namespace dragd3d::test
