// The normals an edited mesh is written with: recomputed from its new positions the way the
// input's were made, so every other program shades the deformed faces with their own normals
// (docs/mesh.md "Normals of an edited mesh").
#pragma once

#include <Eigen/Core>

#include "dragd3d/mesh/mesh.h"

namespace dragd3d {

/// Recomputes `mesh.N` from `mesh.V` keeping how the file shared its normals:
/// - a file whose every face uses one normal index on all three corners has face normals (flat
///   shading): each face gets its own unit normal;
/// - otherwise a normal belongs to a vertex: the area-weighted mean (Σ of the faces' e1×e2) of the
///   faces around that vertex whose corner uses it, so hard edges (one vertex, several normals)
///   stay hard.
/// Where the file shares one normal index between several faces (flat) or vertices (smooth) that
/// no longer agree, the first keeps the index and the others get new rows appended to N (FN
/// updated); otherwise N keeps its size and FN is unchanged, index for index. Corners without a
/// normal (FN = −1) and normals no corner uses are left as they are, as is a normal whose faces
/// all have zero area. Does nothing to a mesh without normals.
void recompute_normals(Mesh& mesh);

/// `mesh` with the positions `V` (#V×3, the same vertex order) and its normals recomputed by
/// recompute_normals: what an edit, ARAP or a saved pose writes.
Mesh with_positions(const Mesh& mesh, const Eigen::MatrixXd& V);

}  // namespace dragd3d
