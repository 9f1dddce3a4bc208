// Welding coincident vertices: a triangle soup (every triangle with its own three vertices, as
// some exporters and STL converters write them) becomes one connected surface for the edit, and
// the result maps back onto the file's own vertices (docs/mesh.md "Triangle soups").
#pragma once

#include <Eigen/Core>

namespace dragd3d {

struct WeldResult {
  /// #V: for each vertex, the vertex it is welded to: the lowest-numbered earlier vertex within
  /// the tolerance that is itself kept, else itself (representative[i] ≤ i).
  Eigen::VectorXi representative;
  Eigen::MatrixXi F;  ///< #F×3 the faces on representatives (same face order)
  int merged = 0;     ///< vertices welded onto another
};

/// Welds the vertices of V (#V×3, finite) within `tolerance` (absolute, ≥ 0; 0: exactly equal
/// positions) and rewrites F (#F×3) onto the representatives. A spatial hash of cells of side
/// `tolerance`, so O(#V). Vertices are never moved or removed: the welded-away ones are simply in
/// no face of the result.
WeldResult weld_vertices(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F, double tolerance);

/// The automatic weld's rule: more than half of the faces share no edge with another face (each
/// triangle its own component), the shape of a triangle soup.
bool is_triangle_soup(const Eigen::MatrixXi& F);

}  // namespace dragd3d
