// `POST /api/meshes?name=N`: a mesh the root does not hold, sent by a client (the Blender add-on),
// stored under the root's `uploads/` folder under a new name: never overwriting, never outside the
// root, nothing stored unless the bytes read as a mesh (docs/serve.md).
#pragma once

#include <stdexcept>
#include <string>

#include "dragd3d/serve/file_access.h"

namespace dragd3d::serve {

/// The folder under the root that uploads go to.
inline constexpr const char* kUploadFolder = "uploads";

/// What store_upload() stored.
struct StoredUpload {
  std::string path;  ///< relative to the root, '/' separators ("uploads/elephant-2.obj")
  int vertex_count = 0;
  int face_count = 0;
};

/// The upload folder leads out of the root (a symlink): HTTP 403.
struct UploadOutsideRoot : std::runtime_error {
  using std::runtime_error::runtime_error;
};

/// Stores `bytes` as `uploads/<name>` under the root, or `uploads/<stem>-2<ext>`, `-3`, … when that
/// name is taken (the first free one; claimed atomically, so two uploads never share a name).
/// `name` is a file name: letters, digits, '.', '_' and '-', not starting with '.', ending in .obj,
/// .off or .ply (formats that cannot pull in other files: no .gltf). An OBJ may not name a material
/// library in another folder. The bytes are read as a mesh first; nothing is stored when they do not
/// read. \throw InvalidInput on a bad name or a mesh that does not read (the reader's message),
/// UploadOutsideRoot when uploads/ leads out of the root.
StoredUpload store_upload(const FileAccess& files, const std::string& name, const std::string& bytes);

}  // namespace dragd3d::serve
