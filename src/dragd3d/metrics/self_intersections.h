// Self-intersections of a triangle mesh through CGAL's Polygon_mesh_processing (kept inside
// self_intersections.cpp: no CGAL header reaches the rest of the code).
#pragma once

#include <Eigen/Core>
#include <array>
#include <vector>

namespace dragd3d {

/// The pairs of faces of (V, F) that intersect (CGAL::Polygon_mesh_processing::
/// self_intersections, exact predicates): two faces intersect when their triangles meet anywhere
/// but an edge or a vertex they share. `V` #V×3, `F` #F×3. Returns pairs (i, j), i < j, sorted.
/// Faces of zero area are not paired (CGAL reports them alone); `degenerate`, when given,
/// receives their count.
/// \throw InvalidInput on out-of-range indices; TopologyError when (V, F) is not an oriented
/// 2-manifold (a face CGAL's halfedge mesh cannot take), naming the face.
std::vector<std::array<int, 2>> self_intersecting_face_pairs(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F,
                                                             int* degenerate = nullptr);

}  // namespace dragd3d
