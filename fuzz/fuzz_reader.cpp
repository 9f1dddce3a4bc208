// libFuzzer entry point for one mesh reader (the extension is fixed at compile time, so one
// source builds fuzz_obj, fuzz_ply, fuzz_off and fuzz_gltf). Readers take paths, so each input
// is written to a per-process file first. A dragd3d::Error is the expected outcome for bad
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
std::filesystem::path input_path() {
  static const std::filesystem::path p = [] {
    const std::filesystem::path shm = "/dev/shm";
    const std::filesystem::path dir = std::filesystem::exists(shm) ? shm : std::filesystem::temp_directory_path();
    return dir / ("dragd3d-fuzz-" + std::to_string(::getpid()) + DRAGD3D_FUZZ_EXTENSION);
  }();
  return p;
}
}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const auto path = input_path();
  {
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(data), static_cast<std::streamsize>(size));
  }
  try {
    const dragd3d::Mesh mesh = dragd3d::read_mesh(path);
    // Whatever a reader accepts, validation must handle without failing.
    (void)dragd3d::validate_mesh(mesh);
  } catch (const dragd3d::Error&) {
  }
  return 0;
}
