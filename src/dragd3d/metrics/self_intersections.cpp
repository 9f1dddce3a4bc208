#include "dragd3d/metrics/self_intersections.h"

#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Polygon_mesh_processing/self_intersections.h>
#include <CGAL/Surface_mesh.h>

#include <algorithm>
#include <iterator>
#include <utility>

#include "dragd3d/core/check.h"

namespace dragd3d {

namespace {
using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
using SurfaceMesh = CGAL::Surface_mesh<Kernel::Point_3>;
using FaceIndex = SurfaceMesh::Face_index;
}  // namespace

std::vector<std::array<int, 2>> self_intersecting_face_pairs(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F,
                                                             int* degenerate) {
  DRAGD3D_CHECK(V.cols() == 3 && F.cols() == 3, "self_intersecting_face_pairs: V and F must be #V×3 and #F×3, got {}×{} and {}×{}",
                V.rows(), V.cols(), F.rows(), F.cols());
  const auto nv = V.rows();
  SurfaceMesh sm;
  sm.reserve(static_cast<SurfaceMesh::size_type>(nv), static_cast<SurfaceMesh::size_type>(3 * F.rows() / 2),
             static_cast<SurfaceMesh::size_type>(F.rows()));
  std::vector<SurfaceMesh::Vertex_index> vh(static_cast<size_t>(nv));
  for (Eigen::Index v = 0; v < nv; ++v) vh[static_cast<size_t>(v)] = sm.add_vertex(Kernel::Point_3(V(v, 0), V(v, 1), V(v, 2)));
  for (Eigen::Index f = 0; f < F.rows(); ++f) {
    for (int k = 0; k < 3; ++k)
      DRAGD3D_CHECK(F(f, k) >= 0 && F(f, k) < nv, "self_intersecting_face_pairs: F({}, {}) = {} is out of range (#V = {})", f, k,
                    F(f, k), nv);
    const FaceIndex added = sm.add_face(vh[static_cast<size_t>(F(f, 0))], vh[static_cast<size_t>(F(f, 1))], vh[static_cast<size_t>(F(f, 2))]);
    // Surface_mesh numbers faces in the order they are added, so face index f is face f of F.
    DRAGD3D_CHECK_AS(TopologyError, added != SurfaceMesh::null_face(),
                     "self-intersections: face {} ({}, {}, {}) breaks the oriented 2-manifold CGAL's test needs "
                     "(`dragd3d info MESH` lists the problems)",
                     f, F(f, 0), F(f, 1), F(f, 2));
  }
  std::vector<std::pair<FaceIndex, FaceIndex>> found;
  CGAL::Polygon_mesh_processing::self_intersections(sm, std::back_inserter(found));
  std::vector<std::array<int, 2>> pairs;
  int zero_area = 0;
  for (const auto& [a, b] : found) {
    const int i = static_cast<int>(a.idx()), j = static_cast<int>(b.idx());
    if (i == j) {
      ++zero_area;  // CGAL's marker of a degenerate face, not a pair
      continue;
    }
    pairs.push_back({std::min(i, j), std::max(i, j)});
  }
  std::sort(pairs.begin(), pairs.end());
  pairs.erase(std::unique(pairs.begin(), pairs.end()), pairs.end());
  if (degenerate) *degenerate = zero_area;
  return pairs;
}

}  // namespace dragd3d
