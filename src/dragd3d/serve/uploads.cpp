#include "dragd3d/serve/uploads.h"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cctype>
#include <cerrno>
#include <cstring>
#include <fstream>
#include <sstream>

#include "dragd3d/core/check.h"
#include "dragd3d/core/error.h"
#include "dragd3d/mesh/mesh_io.h"

namespace dragd3d::serve {

namespace fs = std::filesystem;

namespace {

std::string lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return s;
}

void check_name(const std::string& name) {
  DRAGD3D_CHECK(!name.empty(), "name: give the upload's file name (?name=mesh.obj)");
  bool ok = name.size() <= 120 && name[0] != '.';
  for (char c : name) ok = ok && (std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '_' || c == '-');
  DRAGD3D_CHECK(ok, "name = \"{}\": a file name of letters, digits, '.', '_' and '-' (not starting with '.', no folders)",
                name);
  const std::string ext = lower(fs::path(name).extension().string());
  DRAGD3D_CHECK(ext == ".obj" || ext == ".off" || ext == ".ply", "name = \"{}\": expected a .obj, .off or .ply file", name);
  DRAGD3D_CHECK(fs::path(name).stem().string().size() > 0, "name = \"{}\": the file name has no stem", name);
}

// An OBJ's `mtllib` is read relative to the file: one naming another folder could make the server
// read a file outside the root.
void check_obj_references(const std::string& name, const std::string& bytes) {
  std::istringstream in(bytes);
  std::string line;
  for (int n = 1; std::getline(in, line); ++n) {
    const auto start = line.find_first_not_of(" \t");
    if (start == std::string::npos || line.compare(start, 6, "mtllib") != 0) continue;
    const std::string lib = line.substr(start + 6);
    DRAGD3D_CHECK(lib.find('/') == std::string::npos && lib.find('\\') == std::string::npos &&
                      lib.find("..") == std::string::npos,
                  "{}:{}: mtllib names another folder; upload meshes without material libraries", name, n);
  }
}

std::atomic<unsigned> g_counter{0};

}  // namespace

StoredUpload store_upload(const FileAccess& files, const std::string& name, const std::string& bytes) {
  check_name(name);
  if (lower(fs::path(name).extension().string()) == ".obj") check_obj_references(name, bytes);
  std::error_code ec;
  const fs::path folder = files.root() / kUploadFolder;
  const fs::path incoming = folder / ".incoming";  // hidden: the listing skips it
  if (!fs::exists(folder, ec)) fs::create_directory(folder, ec);
  if (!files.contains(folder) || !fs::is_directory(folder, ec))
    throw UploadOutsideRoot(fmt::format("{}/: not a folder under the served folder", kUploadFolder));
  if (!fs::exists(incoming, ec)) fs::create_directory(incoming, ec);
  if (!files.contains(incoming) || !fs::is_directory(incoming, ec))
    throw UploadOutsideRoot(fmt::format("{}/.incoming/: not a folder under the served folder", kUploadFolder));

  const fs::path ext = fs::path(name).extension();
  const std::string stem = fs::path(name).stem().string();
  const fs::path tmp =
      incoming / fmt::format("{}-{}{}", ::getpid(), g_counter.fetch_add(1), lower(ext.string()));
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    out.close();
    if (!out) {
      fs::remove(tmp, ec);
      throw IoError(fmt::format("{}: cannot write the upload", name));
    }
  }
  StoredUpload stored;
  try {
    const Mesh mesh = read_mesh(tmp);
    stored.vertex_count = mesh.num_vertices();
    stored.face_count = mesh.num_faces();
  } catch (const std::exception& e) {
    fs::remove(tmp, ec);
    // The reader names the temporary file; the client knows its upload by the name it gave.
    std::string what = e.what();
    const std::string t = tmp.string();
    for (size_t p; (p = what.find(t)) != std::string::npos;) what.replace(p, t.size(), name);
    throw InvalidInput(what.substr(0, what.find('\n')));
  }
  // link() fails with EEXIST instead of replacing: the name is claimed atomically.
  for (int n = 1; n <= 10000; ++n) {
    const std::string cand = n == 1 ? name : fmt::format("{}-{}{}", stem, n, ext.string());
    const fs::path dest = folder / cand;
    if (::link(tmp.c_str(), dest.c_str()) == 0) {
      fs::remove(tmp, ec);
      stored.path = files.relative(dest);
      return stored;
    }
    if (errno != EEXIST) {
      const std::string why = std::strerror(errno);
      fs::remove(tmp, ec);
      throw IoError(fmt::format("{}: cannot store the upload ({})", cand, why));
    }
  }
  fs::remove(tmp, ec);
  throw IoError(fmt::format("name = \"{}\": no free file name under {}/", name, kUploadFolder));
}

}  // namespace dragd3d::serve
