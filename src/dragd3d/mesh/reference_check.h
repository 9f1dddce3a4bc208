// What a mesh reader asks before it opens a file that the mesh file names (an OBJ's material
// libraries, an MTL's or a glTF's textures, a glTF's buffers): the server confines these to its
// root (docs/serve.md "Security"); the CLI opens what the user's files name.
#pragma once

#include <filesystem>
#include <functional>
#include <string>

namespace dragd3d {

/// Called with `path` (where the reader would open it, not yet opened, perhaps missing) and
/// `as_written` (the name as the mesh file writes it). Throws to refuse the file; the reader
/// then opens nothing more. An empty function accepts every file.
using ReferenceCheck = std::function<void(const std::filesystem::path& path, const std::string& as_written)>;

}  // namespace dragd3d
