#include "dragd3d/serve/save_files.h"

#include <fcntl.h>
#include <stdio.h>
#include <stdlib.h>
#include <sys/stat.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <set>
#include <vector>

#include "dragd3d/core/atomic_file.h"
#include "dragd3d/core/check.h"
#include "dragd3d/mesh/mesh_io.h"

namespace dragd3d::serve {

namespace fs = std::filesystem;

namespace {

constexpr int kMaxStems = 10000;

bool taken(const fs::path& p) {
  std::error_code ec;
  return fs::symlink_status(p, ec).type() != fs::file_type::not_found;  // a dangling link is taken too
}

// A private folder inside `dir`, removed with what is left in it when it goes.
struct PrivateFolder {
  fs::path path;
  explicit PrivateFolder(const fs::path& dir) {
    std::string t = (dir / ".dragd3d-save-XXXXXX").string();
    DRAGD3D_CHECK_AS(IoError, ::mkdtemp(t.data()) != nullptr, "{}: cannot write in the folder ({})",
                     dir.filename().string(), std::strerror(errno));
    path = t;
  }
  ~PrivateFolder() {
    std::error_code ec;
    fs::remove_all(path, ec);  // removes links, never follows them
  }
};

// The textures `dir` already reaches as the mesh names them keep their names (returned, to drop
// their copies); every other takes `<stem>-<file name>`.
std::set<std::string> name_textures(Mesh& mesh, const fs::path& dir, const std::string& stem) {
  std::set<std::string> reached;
  for (Material& m : mesh.materials) {
    if (m.map_Kd.empty() || m.map_Kd_path.empty()) continue;
    std::string rel = m.map_Kd;
    std::replace(rel.begin(), rel.end(), '\\', '/');
    const fs::path relp = fs::path(rel).lexically_normal();
    bool plain = !relp.is_absolute() && !relp.empty();
    for (const fs::path& part : relp) plain = plain && part != "..";
    std::error_code ec;
    if (plain && fs::equivalent(dir / relp, m.map_Kd_path, ec)) {
      reached.insert(relp.generic_string());
      continue;
    }
    m.map_Kd = stem + "-" + m.map_Kd_path.filename().string();
  }
  return reached;
}

// Moves `from` to `to` unless `to` exists (or is a link): false then.
bool move_no_replace(const fs::path& from, const fs::path& to) {
  if (::renameat2(AT_FDCWD, from.c_str(), AT_FDCWD, to.c_str(), RENAME_NOREPLACE) == 0) return true;
  DRAGD3D_CHECK_AS(IoError, errno == EEXIST, "{}: cannot save ({})", to.filename().string(), std::strerror(errno));
  return false;
}

}  // namespace

SavedFiles save_result(Mesh mesh, const fs::path& dir, const std::string& stem, const std::string& ext,
                       const std::string& spec_text) {
  const std::vector<Material> materials = mesh.materials;
  for (int n = 1; n <= kMaxStems; ++n) {
    const std::string cand = n == 1 ? stem : fmt::format("{}-{}", stem, n);
    const bool mtl = !materials.empty() && ext == ".obj";
    if (taken(dir / (cand + ext)) || taken(dir / (cand + ".spec.json")) || (mtl && taken(dir / (cand + ".mtl")))) continue;
    mesh.materials = materials;
    const std::set<std::string> reached = name_textures(mesh, dir, cand);
    const PrivateFolder tmp(dir);
    write_mesh(mesh, tmp.path / (cand + ext));
    write_text_atomic(tmp.path / (cand + ".spec.json"), spec_text);
    // The mesh, its library and the fresh textures are moved; the copies of reached textures dropped.
    std::vector<std::string> names;
    std::error_code ec;
    for (const auto& e : fs::recursive_directory_iterator(tmp.path, ec)) {
      const std::string rel = e.path().lexically_relative(tmp.path).generic_string();
      if (e.is_regular_file(ec) && !reached.count(rel) && rel.find('/') == std::string::npos) names.push_back(rel);
    }
    std::sort(names.begin(), names.end());
    std::vector<std::string> moved;
    for (const std::string& name : names) {
      if (!move_no_replace(tmp.path / name, dir / name)) break;
      moved.push_back(name);
    }
    if (moved.size() == names.size()) return SavedFiles{dir / (cand + ext), dir / (cand + ".spec.json")};
    for (const std::string& name : moved) move_no_replace(dir / name, tmp.path / name);  // another took a name: undo
  }
  throw IoError(fmt::format("{}{}: no free file name for the result", stem, ext));
}

}  // namespace dragd3d::serve
