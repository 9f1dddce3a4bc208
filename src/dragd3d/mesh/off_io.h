// Object File Format: OFF, COFF (vertex colours), NOFF (vertex normals), CNOFF, with `#`
// comments. Polygons are fan-triangulated with the mapping kept; face colours are ignored.
#pragma once

#include <filesystem>

#include "dragd3d/mesh/mesh.h"

namespace dragd3d {

/// Reads an OFF file. \throw IoError naming the file: bad header, counts larger than the file
/// can hold, a number that does not parse, a face index out of range, a truncated file.
Mesh read_off(const std::filesystem::path& path);

/// Writes an OFF file (COFF when the mesh has vertex colours), shortest exact decimals.
void write_off(const Mesh& mesh, const std::filesystem::path& path);

}  // namespace dragd3d
