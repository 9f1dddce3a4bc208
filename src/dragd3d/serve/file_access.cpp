#include "dragd3d/serve/file_access.h"

#include <algorithm>
#include <cctype>
#include <fstream>
#include <nlohmann/json.hpp>

#include "dragd3d/core/check.h"

namespace dragd3d::serve {

namespace fs = std::filesystem;

FileAccess::FileAccess(const fs::path& root) {
  std::error_code ec;
  DRAGD3D_CHECK(fs::is_directory(root, ec), "--root = {}: not a folder", root.string());
  root_ = fs::canonical(root, ec);
  DRAGD3D_CHECK(!ec, "--root = {}: {}", root.string(), ec.message());
}

bool FileAccess::contains(const fs::path& path) const {
  std::error_code ec;
  const fs::path real = fs::weakly_canonical(path, ec);
  if (ec) return false;
  auto r = root_.begin(), p = real.begin();
  for (; r != root_.end(); ++r, ++p)
    if (p == real.end() || *p != *r) return false;
  return true;
}

std::optional<fs::path> FileAccess::resolve(const std::string& relative, bool must_exist) const {
  if (relative.find('\0') != std::string::npos || relative.find('\\') != std::string::npos) return std::nullopt;
  const fs::path rel(relative);
  if (rel.is_absolute() || rel.has_root_name() || rel.has_root_directory()) return std::nullopt;
  for (const fs::path& part : rel)
    if (part == "..") return std::nullopt;
  const fs::path full = root_ / rel;
  std::error_code ec;
  if (must_exist && !fs::exists(full, ec)) return std::nullopt;
  if (!contains(full)) return std::nullopt;  // a symlink on the way leads out
  return fs::weakly_canonical(full, ec);
}

std::string FileAccess::relative(const fs::path& path) const {
  std::error_code ec;
  return fs::weakly_canonical(path, ec).lexically_relative(root_).generic_string();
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
  const nlohmann::json j = nlohmann::json::parse(in, nullptr, /*allow_exceptions=*/false);
  return j.is_object() && j.contains("mesh") && j.contains("handles");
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
