// A specification resolved against its mesh, as the page reads it (GET /api/spec and
// POST /api/spec/resolve, docs/serve.md): the handles as face + barycentric + target, the region
// and the rigidity mask as face lists, and the targets the last target_schedule entry sets, so
// the page checks a spec with the server's own parser and shows what `dragd3d edit` would run.
#pragma once

#include <nlohmann/json.hpp>

#include "dragd3d/deform/edit_spec.h"

namespace dragd3d::serve {

/// {"handles": [{"face", "barycentric", "target", "point"}], "region_faces": [f…] or "all",
/// "rigid_faces": [f…], "final_targets": [[x, y, z]…] (the last target_schedule entry's, else
/// the handles' targets), "iterations", "lr_decay" (the default filled in)}. `resolved` is
/// resolve_edit_spec(spec, mesh).
nlohmann::json resolved_edit_json(const EditSpec& spec, const ResolvedEdit& resolved);

}  // namespace dragd3d::serve
