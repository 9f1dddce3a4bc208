// What an edit accepts but its user would want to know before it runs, said once by every front
// end (the CLI prints it, the server shows it on the page, the Python module raises a
// DragD3DWarning): the list of one-line warnings for a resolved edit (docs/edit.md "Warnings").
#pragma once

#include <string>
#include <vector>

#include "dragd3d/deform/edit.h"
#include "dragd3d/deform/edit_spec.h"
#include "dragd3d/mesh/mesh.h"

namespace dragd3d {

/// The warnings about `edit` (built from `resolved`, itself from `spec` on `input`):
/// - vertices in no face that enter the bounding-box normalisation;
/// - two handles on the same surface point with different targets (named by index: the edit pulls
///   the point to their mean);
/// - a rigidity mask none of whose faces is in the region (it has no effect);
/// - `boundary: hard` with a handle whose corners are all fixed boundary vertices;
/// - a handle on a connected component of a multi-component mesh that lies wholly inside the
///   region, with no pin on it and no vertex shared with a face outside the region (a part that
///   touches the rest at a vertex is held there): that part has no boundary, so it moves as a whole with its
///   handles and can come off the rest (a leg modelled as its own closed part); the warning names
///   the component and says what to do (pin it, weld it, or narrow the region).
/// `mesh` is the mesh the edit works on, `input` the file's (they differ when welded).
std::vector<std::string> edit_warnings(const Mesh& mesh, const Mesh& input, const EditSpec& spec,
                                       const ResolvedEdit& resolved, const Edit& edit);

}  // namespace dragd3d
