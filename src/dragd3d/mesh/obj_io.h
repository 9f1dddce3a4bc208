// Wavefront OBJ + MTL: per-corner UVs and normals, several materials and groups, polygons kept.
//
// Reading: tinyobjloader resolves faces, groups and `usemtl`; the numbers of `v`, `vt` and `vn`
// lines are parsed again here with a correctly rounded parser (tinyobjloader's own parser is off
// by a few ulps on ~60% of values and reads "nan"/"inf" as 0), so V row i is exactly the file's
// i-th `v`, and a write -> read round trip is bit-exact. The MTL is parsed here too, so that
// statements dragd3d does not interpret (e.g. MeshLab's `Tr`) are kept verbatim.
// Polygons are fan-triangulated (corner 0, k, k+1); face_polygon/polygon_sizes keep the mapping.
#pragma once

#include <filesystem>

#include "dragd3d/mesh/mesh.h"
#include "dragd3d/mesh/reference_check.h"

namespace dragd3d {

/// Reads an OBJ file and its material libraries (resolved relative to the OBJ's folder;
/// `map_Kd` resolved relative to the MTL's folder into Material::map_Kd_path).
/// \throw IoError naming the file (and line where known): unreadable file, face index out of
/// range or zero, a `v` line with fewer than 3 numbers, a face with fewer than 3 corners.
/// `check` is asked before each material library and texture is looked for (reference_check.h).
Mesh read_obj(const std::filesystem::path& path, const ReferenceCheck& check = {});

/// Writes an OBJ (and, when the mesh has materials, `<stem>.mtl` next to it). Polygons are
/// written back as the file's polygons when the triangles still form the same fans; otherwise
/// as triangles. Textures: each map_Kd file is copied next to the output (same relative name
/// when it has no "..", else its file name) unless it already resolves from there, so the
/// output folder is self-contained. \throw IoError / InvalidInput.
void write_obj(const Mesh& mesh, const std::filesystem::path& path);

}  // namespace dragd3d
