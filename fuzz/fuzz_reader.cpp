// libFuzzer entry point for one mesh reader (the extension is fixed at compile time, so one
// source builds fuzz_obj, fuzz_ply, fuzz_off and fuzz_gltf). Readers take paths, so each input
// is written to a per-process file first; for OBJ the same bytes are also written as `fuzz.mtl`
// beside it, so an input that says `mtllib fuzz.mtl` fuzzes the MTL parser too (MTL statements
// are unknown to OBJ and vice versa, so one input can be both). A dragd3d::Error is the expected outcome for bad
// input; anything else (crash, sanitizer report, other exception, leak) is a finding.
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>

#include "dragd3d/core/error.h"
#include "dragd3d/mesh/mesh_io.h"
#include "dragd3d/mesh/validate.h"

namespace {
std::filesystem::path input_dir() {
  static const std::filesystem::path p = [] {
    const std::filesystem::path shm = "/dev/shm";
    const std::filesystem::path base = std::filesystem::exists(shm) ? shm : std::filesystem::temp_directory_path();
    const std::filesystem::path dir = base / ("dragd3d-fuzz-" + std::to_string(::getpid()));
    std::filesystem::create_directories(dir);
    return dir;
  }();
  return p;
}

void write_bytes(const std::filesystem::path& path, const uint8_t* data, size_t size) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const auto path = input_dir() / (std::string("input") + DRAGD3D_FUZZ_EXTENSION);
  write_bytes(path, data, size);
  if (std::string(DRAGD3D_FUZZ_EXTENSION) == ".obj") write_bytes(input_dir() / "fuzz.mtl", data, size);
  try {
    const dragd3d::Mesh mesh = dragd3d::read_mesh(path);
    // Whatever a reader accepts, validation must handle without failing.
    (void)dragd3d::validate_mesh(mesh);
  } catch (const dragd3d::Error&) {
  }
  return 0;
}
