// glTF 2.0 (.gltf with embedded or external buffers, and .glb) through Debian's tinygltf.
// Reading concatenates every triangle primitive of every mesh in file order (one group per
// glTF mesh, one Material per glTF material: baseColorFactor -> Kd, baseColorTexture's image
// -> map_Kd). Node transforms are not applied: vertices are kept as the file stores them, so an
// edited mesh maps back index-for-index. glTF stores attributes per vertex, so seams appear as
// duplicate vertices (validate_mesh reports them). UV v is flipped to the OBJ convention (v up).
#pragma once

#include <filesystem>

#include "dragd3d/mesh/mesh.h"
#include "dragd3d/mesh/reference_check.h"

namespace dragd3d {

/// True when dragd3d was built with tinygltf (otherwise the two functions below throw).
bool gltf_supported();

/// Reads a .gltf or .glb file. \throw IoError naming the file. `check` is asked before each
/// external buffer or image is looked for (reference_check.h).
Mesh read_gltf(const std::filesystem::path& path, const ReferenceCheck& check = {});

/// Writes .gltf (buffers embedded as data URIs) or .glb, positions as float32 (glTF's type).
/// Corners whose UV/normal indices differ from the vertex index are split into extra glTF
/// vertices; a mesh read from glTF keeps its vertex order. Textures are copied as for OBJ.
void write_gltf(const Mesh& mesh, const std::filesystem::path& path);

}  // namespace dragd3d
