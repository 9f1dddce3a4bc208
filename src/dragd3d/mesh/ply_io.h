// Stanford PLY, ASCII and binary (little and big endian). Reads vertex x/y/z, optional
// nx/ny/nz, red/green/blue, s/t (or u/v, texture_u/texture_v) and faces as `vertex_indices`
// or `vertex_index` lists of any integer type, plus MeshLab's per-corner `texcoord` lists.
// Other elements and properties are skipped. Every count in the header is checked against
// the bytes actually present before anything is allocated, so a header that lies is a
// one-line error, never a crash or a huge allocation.
#pragma once

#include <filesystem>

#include "dragd3d/mesh/mesh.h"

namespace dragd3d {

enum class PlyEncoding { Ascii, BinaryLittleEndian, BinaryBigEndian };

/// Reads a PLY file. \throw IoError naming the file and what is wrong.
Mesh read_ply(const std::filesystem::path& path);

/// Writes a PLY file (positions as double, so the round trip is exact). Per-vertex normals
/// and UVs are written when the mesh's corners index them per vertex; otherwise per-corner
/// UVs go to a face `texcoord` list (MeshLab's convention). Polygons are written as triangles.
void write_ply(const Mesh& mesh, const std::filesystem::path& path,
               PlyEncoding encoding = PlyEncoding::BinaryLittleEndian);

}  // namespace dragd3d
