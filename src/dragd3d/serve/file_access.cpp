#include "dragd3d/serve/file_access.h"

#include <sys/stat.h>

#include <algorithm>
#include <cctype>
#include <deque>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "dragd3d/core/check.h"
#include "dragd3d/serve/json_body.h"

namespace dragd3d::serve {

namespace fs = std::filesystem;

FileAccess::FileAccess(const fs::path& root) {
  std::error_code ec;
  DRAGD3D_CHECK(fs::is_directory(root, ec), "--root = {}: not a folder", root.string());
  root_ = fs::canonical(root, ec);
  DRAGD3D_CHECK(!ec, "--root = {}: {}", root.string(), ec.message());
}

namespace {

constexpr int kMaxLinks = 40;  // as the kernel's ELOOP limit

// `path` with every symlink followed, as the kernel would, except that a missing component (or a
// dangling link's missing target) is taken as written: the result is where an open would land.
// nullopt after kMaxLinks links (a loop).
std::optional<fs::path> follow_links(const fs::path& path) {
  std::deque<fs::path> todo(path.begin(), path.end());
  fs::path real = "/";
  int links = 0;
  while (!todo.empty()) {
    const fs::path part = todo.front();
    todo.pop_front();
    if (part.empty() || part == "." || part == "/") continue;
    if (part == "..") {
      real = real.parent_path();
      continue;
    }
    const fs::path next = real / part;
    struct stat st {};
    if (::lstat(next.c_str(), &st) == 0 && S_ISLNK(st.st_mode)) {
      if (++links > kMaxLinks) return std::nullopt;
      std::error_code ec;
      const fs::path target = fs::read_symlink(next, ec);
      if (ec) return std::nullopt;
      if (target.is_absolute()) real = "/";
      todo.insert(todo.begin(), target.begin(), target.end());
      continue;
    }
    real = next;
  }
  return real;
}

}  // namespace

bool FileAccess::contains(const fs::path& path) const {
  return locate(path.string(), root_).has_value();
}

std::optional<fs::path> FileAccess::locate(const std::string& path, const fs::path& base) const {
  if (path.find('\0') != std::string::npos || path.find('\\') != std::string::npos) return std::nullopt;
  const fs::path p(path);
  const std::optional<fs::path> real = follow_links(p.is_absolute() ? p : base / p);
  if (!real) return std::nullopt;
  auto r = root_.begin(), q = real->begin();
  for (; r != root_.end(); ++r, ++q)
    if (q == real->end() || *q != *r) return std::nullopt;
  return real;
}

fs::path FileAccess::require(const std::string& path, const fs::path& base, const std::string& what) const {
  std::optional<fs::path> p = locate(path, base);
  if (!p) throw OutsideRoot(fmt::format("{} = \"{}\": outside the served folder", what, path));
  return *p;
}

ReferenceCheck FileAccess::reference_check() const {
  return [this](const fs::path& path, const std::string& as_written) {
    if (!locate(path.string(), root_)) throw OutsideRoot(fmt::format("\"{}\", named by the mesh: outside the served folder", as_written));
  };
}

std::optional<fs::path> FileAccess::resolve(const std::string& relative, bool must_exist) const {
  std::optional<fs::path> p = locate(relative, root_);
  std::error_code ec;
  if (p && must_exist && !fs::exists(*p, ec)) return std::nullopt;
  return p;
}

std::string FileAccess::relative(const fs::path& path) const {
  const std::optional<fs::path> p = locate(path.string(), root_);
  return (p ? *p : path).lexically_relative(root_).generic_string();
}

namespace {

bool is_mesh(const fs::path& p) {
  std::string e = p.extension().string();
  std::transform(e.begin(), e.end(), e.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return e == ".obj" || e == ".ply" || e == ".off" || e == ".gltf" || e == ".glb";
}

bool is_spec(const fs::path& p) {
  if (p.extension() != ".json") return false;
  std::error_code ec;
  if (fs::file_size(p, ec) > (4u << 20) || ec) return false;
  std::ifstream in(p, std::ios::binary);
  std::stringstream text;
  text << in.rdbuf();
  try {
    const nlohmann::json j = parse_json_bounded(text.str(), p.filename().string());
    return j.is_object() && j.contains("mesh") && j.contains("handles");
  } catch (const std::exception&) {
    return false;
  }
}

bool skipped_folder(const std::string& name) {
  return name.empty() || name[0] == '.' || name == "node_modules" || name.rfind("build", 0) == 0 ||
         name.rfind("out", 0) == 0;
}

}  // namespace

FileAccess::Listing FileAccess::list(int limit, int max_depth) const {
  Listing out;
  std::error_code ec;
  fs::recursive_directory_iterator it(root_, fs::directory_options::skip_permission_denied, ec), end;
  for (; !ec && it != end; it.increment(ec)) {
    const fs::directory_entry& e = *it;
    if (e.is_directory(ec)) {
      if (it.depth() >= max_depth || skipped_folder(e.path().filename().string())) it.disable_recursion_pending();
      continue;
    }
    if (!e.is_regular_file(ec) || !contains(e.path())) continue;
    if (is_mesh(e.path())) {
      if (static_cast<int>(out.meshes.size()) < limit) out.meshes.push_back(relative(e.path()));
      else out.truncated = true;
    } else if (is_spec(e.path())) {
      if (static_cast<int>(out.specs.size()) < limit) out.specs.push_back(relative(e.path()));
      else out.truncated = true;
    }
  }
  std::sort(out.meshes.begin(), out.meshes.end());
  std::sort(out.specs.begin(), out.specs.end());
  return out;
}

std::string content_type_for(const fs::path& path) {
  std::string e = path.extension().string();
  std::transform(e.begin(), e.end(), e.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  if (e == ".html") return "text/html; charset=utf-8";
  if (e == ".js" || e == ".mjs") return "text/javascript; charset=utf-8";
  if (e == ".css") return "text/css; charset=utf-8";
  if (e == ".json") return "application/json";
  if (e == ".png") return "image/png";
  if (e == ".jpg" || e == ".jpeg") return "image/jpeg";
  if (e == ".svg") return "image/svg+xml";
  if (e == ".txt" || e == ".mtl") return "text/plain; charset=utf-8";
  return "application/octet-stream";
}

}  // namespace dragd3d::serve
