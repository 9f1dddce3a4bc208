// libFuzzer entry points for what `dragd3d serve` parses from clients (issue 34): fuzz_upload
// sends each input through store_upload() as an .obj, .off or .ply upload (the first byte picks
// which), so the reader reads it in its private folder with the upload's reference check;
// fuzz_mtl reads an OBJ whose material library is the input, under a root-confined
// FileAccess::reference_check(), so the MTL parser and its texture lookups are fuzzed with the
// server's confinement. A dragd3d::Error or an OutsideRoot refusal is the expected outcome for bad
// input; anything else (crash, sanitizer report, other exception, a file written outside the
// root) is a finding.
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>

#include "dragd3d/core/error.h"
#include "dragd3d/mesh/mesh_io.h"
#include "dragd3d/serve/file_access.h"
#include "dragd3d/serve/uploads.h"

namespace {

namespace fs = std::filesystem;

const fs::path& root() {
  static const fs::path p = [] {
    const fs::path base = fs::exists("/dev/shm") ? fs::path("/dev/shm") : fs::temp_directory_path();
    const fs::path dir = base / ("dragd3d-fuzz-serve-" + std::to_string(::getpid())) / "root";
    fs::create_directories(dir);
    return fs::canonical(dir);
  }();
  return p;
}

void fuzz_upload(const uint8_t* data, size_t size) {
  static const dragd3d::serve::FileAccess files(root());
  static const char* const kNames[] = {"fuzz.obj", "fuzz.off", "fuzz.ply"};
  const std::string name = kNames[size > 0 ? data[0] % 3 : 0];
  const std::string bytes(reinterpret_cast<const char*>(data) + (size > 0 ? 1 : 0), size > 0 ? size - 1 : 0);
  try {
    const dragd3d::serve::StoredUpload u = dragd3d::serve::store_upload(files, name, bytes);
    fs::remove(root() / u.path);
  } catch (const dragd3d::Error&) {
  } catch (const dragd3d::serve::OutsideRoot&) {
  }
}

void fuzz_mtl(const uint8_t* data, size_t size) {
  static const dragd3d::serve::FileAccess files(root());
  static const fs::path obj = [] {
    const fs::path p = root() / "fuzz.obj";
    std::ofstream(p) << "mtllib fuzz.mtl\nusemtl m\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nf 1/1 2/2 3/3\n";
    return p;
  }();
  {
    std::ofstream out(root() / "fuzz.mtl", std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  }
  try {
    const dragd3d::Mesh mesh = dragd3d::read_mesh(obj, files.reference_check());
    for (const dragd3d::Material& m : mesh.materials)
      if (!m.map_Kd_path.empty() && !files.contains(m.map_Kd_path)) std::abort();  // a texture escaped the check
  } catch (const dragd3d::Error&) {
  } catch (const dragd3d::serve::OutsideRoot&) {
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (std::string(DRAGD3D_FUZZ_TARGET) == "upload")
    fuzz_upload(data, size);
  else
    fuzz_mtl(data, size);
  return 0;
}
