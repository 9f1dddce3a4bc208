#include "dragd3d/job/edit_warnings.h"

#include <fmt/format.h>

#include <algorithm>

#include "dragd3d/mesh/topology.h"

namespace dragd3d {

namespace {

Eigen::Vector3d rest_point(const Mesh& mesh, const SurfaceHandle& h) {
  Eigen::Vector3d p = Eigen::Vector3d::Zero();
  for (int c = 0; c < 3; ++c) p += h.barycentric[c] * mesh.V.row(mesh.F(h.face, c)).transpose();
  return p;
}

}  // namespace

std::vector<std::string> edit_warnings(const Mesh& mesh, const Mesh& input, const EditSpec& spec,
                                       const ResolvedEdit& resolved, const Edit& edit) {
  std::vector<std::string> w;
  const std::vector<SurfaceHandle>& handles = resolved.settings.handles;
  const SubMesh& roi = edit.roi();

  const std::vector<int> loose = unreferenced_vertices(input.F, input.num_vertices());  // not the welded-away
  if (!loose.empty() && !spec.normalisation)
    w.push_back(fmt::format("mesh: {} vertices are in no face (V[{}] first); the normalisation (the bounding box of "
                            "every vertex) counts them, so they change the edit: drop them, or give normalisation=",
                            loose.size(), loose[0]));

  for (size_t k = 0; k < handles.size(); ++k)
    for (size_t l = 0; l < k; ++l)
      if (handles[k].face == handles[l].face && handles[k].barycentric == handles[l].barycentric &&
          handles[k].target != handles[l].target)
        w.push_back(fmt::format("handles {} and {} are the same surface point with different targets: the edit pulls "
                                "it to the mean of the two",
                                l, k));

  if (spec.rigid) {
    const std::vector<int>& rigid = resolved.settings.rigid_faces;
    const bool any_inside = std::any_of(rigid.begin(), rigid.end(), [&](int f) {
      return f >= 0 && f < roi.face_from_full.size() && roi.face_from_full[f] >= 0;
    });
    if (!any_inside)
      w.push_back(rigid.empty() ? std::string("rigid: the mask selects no face, so it has no effect")
                                : fmt::format("rigid: none of the mask's {} face(s) (first: {}) is in the region that "
                                              "moves, so the mask has no effect; grow the region or fix the mask",
                                              rigid.size(), rigid[0]));
  }

  if (spec.boundary == BoundaryMode::Hard)
    for (size_t k = 0; k < handles.size(); ++k) {
      bool fixed = true;  // every corner the handle's point depends on is a (fixed) boundary vertex
      for (int c = 0; c < 3; ++c)
        if (handles[k].barycentric[c] != 0)
          fixed = fixed && std::binary_search(roi.boundary_vertices.begin(), roi.boundary_vertices.end(),
                                              roi.vertex_from_full[mesh.F(handles[k].face, c)]);
      if (fixed)
        w.push_back(fmt::format("boundary \"hard\": handle {} lies on the region's boundary, which stays where it is, "
                                "so it cannot move towards its target; grow the region around it or use boundary "
                                "\"soft\"",
                                k));
    }

  // A part of its own wholly inside the region, touching the rest nowhere: no boundary holds it,
  // so (without a pin) its translation is free and the handles carry it off the rest of the mesh.
  int ncomp = 0;
  const Eigen::VectorXi comp = connected_components(mesh.F, &ncomp);
  if (ncomp > 1) {
    const double diagonal = bounding_box_diagonal(mesh.V);
    std::vector<int> faces(static_cast<size_t>(ncomp), 0), in_roi(static_cast<size_t>(ncomp), 0),
        first_face(static_cast<size_t>(ncomp), -1);
    std::vector<char> pinned(static_cast<size_t>(ncomp), 0), warned(static_cast<size_t>(ncomp), 0);
    std::vector<char> on_boundary(static_cast<size_t>(roi.V.rows()), 0);
    for (int v : roi.boundary_vertices) on_boundary[static_cast<size_t>(v)] = 1;
    for (Eigen::Index f = 0; f < comp.size(); ++f) {
      const auto c = static_cast<size_t>(comp[f]);
      ++faces[c];
      in_roi[c] += roi.face_from_full[f] >= 0;
      if (first_face[c] < 0) first_face[c] = static_cast<int>(f);
      // A part that meets the rest at a vertex shares it with a face outside: the ROI's boundary holds it.
      for (int k = 0; k < 3; ++k) {
        const int v = roi.vertex_from_full[mesh.F(f, k)];
        if (v >= 0 && on_boundary[static_cast<size_t>(v)]) pinned[c] = 1;
      }
    }
    for (const SurfaceHandle& h : handles)  // Edit's pin rule (kPinTolerance = 1e-9 of the diagonal)
      if ((h.target - rest_point(mesh, h)).norm() <= 1e-9 * diagonal) pinned[static_cast<size_t>(comp[h.face])] = 1;
    for (size_t k = 0; k < handles.size(); ++k) {
      const auto c = static_cast<size_t>(comp[handles[k].face]);
      if (warned[c] || pinned[c] || in_roi[c] != faces[c]) continue;
      warned[c] = 1;
      w.push_back(fmt::format(
          "region: handle {} is on a separate part of the mesh (component {} of {}: {} faces from face {}) that lies "
          "wholly inside the region, so nothing holds it and it moves as a whole with its handles, off the rest of "
          "the mesh if the targets say so; pin it (a handle with offset [0, 0, 0] on it), weld it to the rest if "
          "its vertices meet the rest (--weld), or choose a region that ends on it",
          k, c, ncomp, faces[c], first_face[c]));
    }
  }
  return w;
}

}  // namespace dragd3d
