// Reading and writing meshes by file extension (.obj, .ply, .off, .gltf, .glb). Every reader
// checks what it reads (counts, indices, sizes) and throws IoError naming the file; every writer
// writes to a temporary name and renames, and never overwrites the mesh's own source file.
#pragma once

#include <filesystem>

#include "dragd3d/mesh/mesh.h"
#include "dragd3d/mesh/reference_check.h"

namespace dragd3d {

/// The format a path's extension names (case-insensitive), or MeshFormat::Unknown.
MeshFormat mesh_format_from_path(const std::filesystem::path& path);

/// Lower-case name of a format ("obj", "ply", ...).
const char* mesh_format_name(MeshFormat format);

/// Reads the mesh at `path`, choosing the reader from the extension. Sets source_path and
/// source_format. \throw IoError (unreadable, corrupt, unknown extension), each message
/// starting with the file name.
Mesh read_mesh(const std::filesystem::path& path);

/// The same, asking `check` before opening any file the mesh names (material libraries,
/// textures, glTF buffers); what `check` throws propagates.
Mesh read_mesh(const std::filesystem::path& path, const ReferenceCheck& check);

/// Writes `mesh` to `path` in the format its extension names, atomically.
/// \throw IoError when `path` is the mesh's source file (inputs are never overwritten), the
/// extension is unknown or the write fails; InvalidInput when the mesh is inconsistent.
void write_mesh(const Mesh& mesh, const std::filesystem::path& path);

/// Throws IoError when `path` is (or would replace) `mesh.source_path` or another file the
/// mesh was read from (its material library). Used by every writer.
void check_not_source(const Mesh& mesh, const std::filesystem::path& path);

/// Throws IoError, before any work is done, when write_mesh(mesh, path) would refuse: `path`, or
/// the material library an OBJ writes beside it, is one of the files the mesh was read from (an
/// output folder that is the input's own folder). The message names the output folder.
void check_mesh_writable(const Mesh& mesh, const std::filesystem::path& path);

/// Checks that a mesh's arrays agree with each other (F indices in range, FUV/FN/per-face
/// arrays sized #F, ...). \throw InvalidInput naming the array and index.
void check_mesh_arrays(const Mesh& mesh, const char* context);

}  // namespace dragd3d
