// `POST /api/meshes?name=N`: a mesh the root does not hold, sent by a client (the Blender add-on),
// stored under the root's `uploads/` folder under a new name: never overwriting, never outside the
// root, nothing stored unless the bytes read as a mesh (docs/serve.md).
#pragma once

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

/// Stores `bytes` as `uploads/<name>` under the root, or `uploads/<stem>-2<ext>`, `-3`, … when that
/// name is taken (the first free one; claimed atomically, so two uploads never share a name).
/// `name` is a file name: letters, digits, '.', '_' and '-', not starting with '.', ending in .obj,
/// .off or .ply (formats that cannot pull in other files: no .gltf). The bytes are first written
/// into a private folder (unpredictable name, O_EXCL|O_NOFOLLOW) and read there by the mesh reader
/// itself, which may look for an OBJ's material libraries only beside it; nothing is stored when
/// they do not read. \throw InvalidInput on a bad name, a mesh that does not read (the reader's
/// message) or one naming a file in another folder; OutsideRoot when uploads/ leads out of the root.
StoredUpload store_upload(const FileAccess& files, const std::string& name, const std::string& bytes);

}  // namespace dragd3d::serve
