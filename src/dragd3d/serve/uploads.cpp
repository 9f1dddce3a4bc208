#include "dragd3d/serve/uploads.h"

#include <fcntl.h>
#include <stdlib.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cstring>

#include "dragd3d/core/check.h"
#include "dragd3d/core/error.h"
#include "dragd3d/mesh/mesh_io.h"

namespace dragd3d::serve {

namespace fs = std::filesystem;

namespace {

std::string lowercase(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return s;
}

void check_name(const std::string& name) {
  DRAGD3D_CHECK(!name.empty(), "name: give the upload's file name (?name=mesh.obj)");
  bool ok = name.size() <= 120 && name[0] != '.';
  for (char c : name) ok = ok && (std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '_' || c == '-');
  DRAGD3D_CHECK(ok, "name = \"{}\": a file name of letters, digits, '.', '_' and '-' (not starting with '.', no folders)",
                name);
  const std::string ext = lowercase(fs::path(name).extension().string());
  DRAGD3D_CHECK(ext == ".obj" || ext == ".off" || ext == ".ply", "name = \"{}\": expected a .obj, .off or .ply file", name);
  DRAGD3D_CHECK(fs::path(name).stem().string().size() > 0, "name = \"{}\": the file name has no stem", name);
}

// The upload's bytes in a file of its own: a fresh private folder (mkdtemp: unpredictable, 0700)
// under `incoming`, the file created with O_EXCL|O_NOFOLLOW. Removed with the folder when it goes.
struct IncomingFile {
  fs::path folder, path;
  IncomingFile(const fs::path& incoming, const std::string& file_name, const std::string& bytes) {
    std::string t = (incoming / "XXXXXX").string();
    DRAGD3D_CHECK_AS(IoError, ::mkdtemp(t.data()) != nullptr, "{}: cannot store the upload ({})", file_name,
                     std::strerror(errno));
    folder = t;
    path = folder / file_name;
    const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_NOFOLLOW | O_CLOEXEC, 0644);
    DRAGD3D_CHECK_AS(IoError, fd >= 0, "{}: cannot store the upload ({})", file_name, std::strerror(errno));
    size_t done = 0;
    while (done < bytes.size()) {
      const ssize_t w = ::write(fd, bytes.data() + done, bytes.size() - done);
      if (w <= 0) break;
      done += static_cast<size_t>(w);
    }
    const bool ok = done == bytes.size() && ::close(fd) == 0;
    DRAGD3D_CHECK_AS(IoError, ok, "{}: cannot write the upload", file_name);
  }
  ~IncomingFile() {
    std::error_code ec;
    fs::remove_all(folder, ec);
  }
};

}  // namespace

StoredUpload store_upload(const FileAccess& files, const std::string& name, const std::string& bytes) {
  check_name(name);
  std::error_code ec;
  const fs::path folder = files.root() / kUploadFolder;
  const fs::path incoming = folder / ".incoming";  // hidden: the listing skips it
  if (!fs::exists(folder, ec)) fs::create_directory(folder, ec);
  if (!files.contains(folder) || !fs::is_directory(folder, ec))
    throw OutsideRoot(fmt::format("{}/: not a folder under the served folder", kUploadFolder));
  if (!fs::exists(incoming, ec)) fs::create_directory(incoming, ec);
  if (!files.contains(incoming) || !fs::is_directory(incoming, ec))
    throw OutsideRoot(fmt::format("{}/.incoming/: not a folder under the served folder", kUploadFolder));

  const fs::path ext = fs::path(name).extension();
  const std::string stem = fs::path(name).stem().string();
  const IncomingFile tmp(incoming, "upload" + lowercase(ext.string()), bytes);
  StoredUpload stored;
  try {
    // Read by the reader itself, as every later read will be: a material library or texture may
    // only sit beside the mesh (in uploads/ once stored), so nothing else is looked at now.
    const Mesh mesh = read_mesh(tmp.path, [&](const fs::path& p, const std::string& as_written) {
      if (p.lexically_normal().parent_path() != tmp.folder)
        throw InvalidInput(fmt::format("{}: names \"{}\" in another folder; upload meshes whose material "
                                       "libraries and textures sit beside them",
                                       name, as_written));
    });
    stored.vertex_count = mesh.num_vertices();
    stored.face_count = mesh.num_faces();
  } catch (const std::exception& e) {
    // The reader names the temporary file; the client knows its upload by the name it gave.
    std::string what = e.what();
    const std::string t = tmp.path.string();
    for (size_t p; (p = what.find(t)) != std::string::npos;) what.replace(p, t.size(), name);
    throw InvalidInput(what.substr(0, what.find('\n')));
  }
  // link() fails with EEXIST instead of replacing (a link at the name included): the name is
  // claimed atomically.
  for (int n = 1; n <= 10000; ++n) {
    const std::string cand = n == 1 ? name : fmt::format("{}-{}{}", stem, n, ext.string());
    const fs::path dest = folder / cand;
    if (::link(tmp.path.c_str(), dest.c_str()) == 0) {
      stored.path = files.relative(dest);
      return stored;
    }
    if (errno != EEXIST) throw IoError(fmt::format("{}: cannot store the upload ({})", cand, std::strerror(errno)));
  }
  throw IoError(fmt::format("name = \"{}\": no free file name under {}/", name, kUploadFolder));
}

}  // namespace dragd3d::serve
