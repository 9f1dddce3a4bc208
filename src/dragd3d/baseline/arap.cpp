#include "dragd3d/baseline/arap.h"

#include <CGAL/Simple_cartesian.h>
#include <CGAL/Surface_mesh.h>
#include <CGAL/Surface_mesh_deformation.h>

#include <algorithm>

#include "dragd3d/core/check.h"

namespace dragd3d {

namespace {

using Kernel = CGAL::Simple_cartesian<double>;
using Point = Kernel::Point_3;
using SurfaceMesh = CGAL::Surface_mesh<Point>;
using VertexIndex = SurfaceMesh::Vertex_index;

template <CGAL::Deformation_algorithm_tag Tag>
void run_deformation(SurfaceMesh& sm, const std::vector<VertexIndex>& roi,
                     const std::vector<VertexIndex>& controls, const Eigen::MatrixXd& targets,
                     const ArapOptions& options) {
  CGAL::Surface_mesh_deformation<SurfaceMesh, CGAL::Default, CGAL::Default, Tag> dm(sm);
  dm.insert_roi_vertices(roi.begin(), roi.end());
  for (VertexIndex v : controls) dm.insert_control_vertex(v);
  if constexpr (Tag == CGAL::SRE_ARAP) dm.set_sre_arap_alpha(options.sre_alpha);
  DRAGD3D_CHECK_AS(SolverError, dm.preprocess(),
                   "arap: CGAL could not factor the ARAP system (degenerate faces in the region? "
                   "`dragd3d info MESH` lists them)");
  for (size_t k = 0; k < controls.size(); ++k)
    dm.set_target_position(controls[k], Point(targets(static_cast<Eigen::Index>(k), 0),
                                              targets(static_cast<Eigen::Index>(k), 1),
                                              targets(static_cast<Eigen::Index>(k), 2)));
  dm.deform(static_cast<unsigned int>(options.iterations), options.tolerance);
}

}  // namespace

Eigen::MatrixXd arap_deform(const Mesh& mesh, const std::vector<int>& roi_faces,
                            const std::vector<int>& control_vertices, const Eigen::MatrixXd& targets,
                            const ArapOptions& options) {
  const int nv = mesh.num_vertices(), nf = mesh.num_faces();
  DRAGD3D_CHECK(nv > 0 && nf > 0 && mesh.V.cols() == 3 && mesh.F.cols() == 3,
                "arap: the mesh must have vertices and faces, got {}×{} and {}×{}", mesh.V.rows(),
                mesh.V.cols(), mesh.F.rows(), mesh.F.cols());
  DRAGD3D_CHECK(!control_vertices.empty(), "arap: at least one control vertex is needed");
  DRAGD3D_CHECK(targets.rows() == static_cast<Eigen::Index>(control_vertices.size()) && targets.cols() == 3,
                "arap: targets must be #controls×3 ({}×3), got {}×{}", control_vertices.size(), targets.rows(),
                targets.cols());
  DRAGD3D_CHECK(targets.allFinite(), "arap: targets must be finite");
  DRAGD3D_CHECK(options.iterations > 0, "arap: iterations must be > 0, got {}", options.iterations);
  DRAGD3D_CHECK(mesh.V.allFinite(), "arap: the mesh has non-finite coordinates");

  std::vector<char> in_roi(static_cast<size_t>(nf), roi_faces.empty() ? 1 : 0);
  for (int f : roi_faces) {
    DRAGD3D_CHECK(f >= 0 && f < nf, "arap: region face {} is out of range (mesh has {} faces)", f, nf);
    in_roi[static_cast<size_t>(f)] = 1;
  }
  for (int f = 0; f < nf; ++f)
    for (int k = 0; k < 3; ++k)
      DRAGD3D_CHECK(mesh.F(f, k) >= 0 && mesh.F(f, k) < nv, "arap: F({}, {}) = {} is out of range", f, k,
                    mesh.F(f, k));
  // ROI vertices, and the fixed boundary: ROI vertices that a face outside the ROI also uses.
  std::vector<char> roi_vertex(static_cast<size_t>(nv), 0), outside_vertex(static_cast<size_t>(nv), 0);
  for (int f = 0; f < nf; ++f)
    for (int k = 0; k < 3; ++k) (in_roi[static_cast<size_t>(f)] ? roi_vertex : outside_vertex)[static_cast<size_t>(mesh.F(f, k))] = 1;
  std::vector<char> free_vertex(static_cast<size_t>(nv), 0);
  for (int v = 0; v < nv; ++v) free_vertex[static_cast<size_t>(v)] = roi_vertex[static_cast<size_t>(v)] && !outside_vertex[static_cast<size_t>(v)];
  for (size_t k = 0; k < control_vertices.size(); ++k) {
    const int v = control_vertices[k];
    DRAGD3D_CHECK(v >= 0 && v < nv, "arap: control vertex {} (handle {}) is out of range (mesh has {} vertices)", v, k, nv);
    DRAGD3D_CHECK(roi_vertex[static_cast<size_t>(v)], "arap: control vertex {} (handle {}) is not in the region", v, k);
    DRAGD3D_CHECK(free_vertex[static_cast<size_t>(v)],
                  "arap: control vertex {} (handle {}) lies on the region's fixed boundary; enlarge the region", v, k);
  }

  // CGAL's mesh: the ROI faces and every face touching an ROI vertex, so that the rotations
  // of the fixed one-ring are estimated over their full stars, as on the whole mesh.
  std::vector<int> local(static_cast<size_t>(nv), -1);
  std::vector<int> global;
  SurfaceMesh sm;
  std::vector<VertexIndex> handle(static_cast<size_t>(nv));
  auto local_vertex = [&](int v) {
    if (local[static_cast<size_t>(v)] < 0) {
      local[static_cast<size_t>(v)] = static_cast<int>(global.size());
      global.push_back(v);
      handle[static_cast<size_t>(v)] = sm.add_vertex(Point(mesh.V(v, 0), mesh.V(v, 1), mesh.V(v, 2)));
    }
    return handle[static_cast<size_t>(v)];
  };
  for (int f = 0; f < nf; ++f) {
    const bool touches = in_roi[static_cast<size_t>(f)] || roi_vertex[static_cast<size_t>(mesh.F(f, 0))] ||
                         roi_vertex[static_cast<size_t>(mesh.F(f, 1))] || roi_vertex[static_cast<size_t>(mesh.F(f, 2))];
    if (!touches) continue;
    const VertexIndex a = local_vertex(mesh.F(f, 0)), b = local_vertex(mesh.F(f, 1)), c = local_vertex(mesh.F(f, 2));
    DRAGD3D_CHECK_AS(TopologyError, sm.add_face(a, b, c) != SurfaceMesh::null_face(),
                     "arap: face {} ({}, {}, {}) cannot join the region's mesh: the region or its "
                     "one-ring is not an oriented manifold (`dragd3d info MESH` lists the problems)",
                     f, mesh.F(f, 0), mesh.F(f, 1), mesh.F(f, 2));
  }
  std::vector<VertexIndex> roi, controls;
  std::vector<char> is_control(static_cast<size_t>(nv), 0);
  for (int v : control_vertices) is_control[static_cast<size_t>(v)] = 1;
  for (int v : global)
    if (free_vertex[static_cast<size_t>(v)] && !is_control[static_cast<size_t>(v)]) roi.push_back(handle[static_cast<size_t>(v)]);
  for (int v : control_vertices) controls.push_back(handle[static_cast<size_t>(v)]);

  if (options.mode == ArapMode::SreArap)
    run_deformation<CGAL::SRE_ARAP>(sm, roi, controls, targets, options);
  else
    run_deformation<CGAL::ORIGINAL_ARAP>(sm, roi, controls, targets, options);

  // Only free vertices take CGAL's positions: everything else stays bit-for-bit.
  Eigen::MatrixXd out = mesh.V;
  for (int v : global) {
    if (!free_vertex[static_cast<size_t>(v)]) continue;
    const Point& p = sm.point(handle[static_cast<size_t>(v)]);
    out.row(v) << p.x(), p.y(), p.z();
  }
  for (size_t k = 0; k < control_vertices.size(); ++k) out.row(control_vertices[k]) = targets.row(static_cast<Eigen::Index>(k));
  return out;
}

}  // namespace dragd3d
