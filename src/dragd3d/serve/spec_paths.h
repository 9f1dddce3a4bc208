// The paths a specification sent to the server names, confined to the root before the
// specification is parsed (the parser looks at the mesh file, the job opens the model): `mesh`
// and `model`, in the specification and in its overrides. A `model` is a folder or file under the
// root, or a Hugging Face id ORG/NAME[@REVISION] looked up in the server's cache only — never a
// path relative to the server's working folder.
#pragma once

#include <filesystem>
#include <nlohmann/json.hpp>

#include "dragd3d/serve/file_access.h"

namespace dragd3d::serve {

/// Checks `mesh` and `model` in `spec` and `overrides` (paths relative to `base`, an absolute
/// folder under the root) and rewrites each `model` to the absolute folder it names (under the
/// root, or the cache's snapshot; a model that is neither stays a path under the root, which
/// fails to load naming it). \throw OutsideRoot (403) for a path outside the root, whether it
/// exists or not.
void confine_spec_paths(const FileAccess& files, const std::filesystem::path& base, nlohmann::json& spec,
                        nlohmann::json& overrides);

/// The `model` to write into a specification saved in `spec_dir`, for a model that
/// confine_spec_paths() rewrote: a folder under the root relative to `spec_dir`, a cache snapshot
/// as its id ORG/NAME@COMMIT; anything else as it is.
std::string model_for_saved_spec(const FileAccess& files, const std::string& model, const std::filesystem::path& spec_dir);

}  // namespace dragd3d::serve
