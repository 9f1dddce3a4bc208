// Writing a job's result beside its input without ever replacing a file or writing through a
// link: everything is first written into a fresh private folder inside the destination (mkdtemp:
// an unpredictable name, mode 0700, so nothing can be planted in it), then each file is moved to
// its name with renameat2(RENAME_NOREPLACE), which fails instead of replacing and never follows
// a link at the destination. A name already taken moves the whole set to the next stem.
#pragma once

#include <filesystem>
#include <string>

#include "dragd3d/mesh/mesh.h"

namespace dragd3d::serve {

/// What save_result() wrote.
struct SavedFiles {
  std::filesystem::path mesh, spec;
};

/// Writes `mesh` as `<stem><ext>` in `dir` (an OBJ's `.mtl` beside it) and `spec_text` as
/// `<stem>.spec.json`, or under `<stem>-2`, `<stem>-3`, … when any of these names is taken.
/// A texture that `dir` already reaches under the name the mesh gives it is referenced as it is;
/// any other is copied under a fresh name `<stem>-<file name>`. \throw IoError.
SavedFiles save_result(Mesh mesh, const std::filesystem::path& dir, const std::string& stem, const std::string& ext,
                       const std::string& spec_text);

}  // namespace dragd3d::serve
