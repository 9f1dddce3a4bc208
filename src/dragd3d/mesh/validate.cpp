#include "dragd3d/mesh/validate.h"

#include <algorithm>

#include "dragd3d/core/check.h"
#include "dragd3d/mesh/mesh_io.h"
#include "dragd3d/mesh/topology.h"

namespace dragd3d {

namespace {

std::string list_of(const std::vector<int>& v, size_t n = kMaxListedIndices) {
  std::string s;
  for (size_t i = 0; i < std::min(n, v.size()); ++i) s += (i ? ", " : "") + std::to_string(v[i]);
  if (v.size() > n) s += ", ...";
  return s;
}

std::vector<int> head(const std::vector<int>& v) {
  return {v.begin(), v.begin() + static_cast<long>(std::min<size_t>(v.size(), kMaxListedIndices))};
}

}  // namespace

std::string MeshReport::summary() const {
  if (problems.empty()) return "no problems";
  std::string s;
  for (const auto& p : problems) s += (s.empty() ? "" : "; ") + p.message;
  return s;
}

const MeshProblem* MeshReport::find(const std::string& id) const {
  for (const auto& p : problems)
    if (p.id == id) return &p;
  return nullptr;
}

MeshReport validate_mesh(const Mesh& m) {
  MeshReport r;
  r.num_vertices = m.num_vertices();
  r.num_faces = m.num_faces();
  r.num_polygons = m.polygon_sizes.empty() ? r.num_faces : static_cast<int>(m.polygon_sizes.size());
  r.num_uvs = static_cast<int>(m.UV.rows());
  r.num_normals = static_cast<int>(m.N.rows());
  r.num_materials = static_cast<int>(m.materials.size());
  r.num_groups = static_cast<int>(m.groups.size());
  r.has_colours = m.C.rows() == m.V.rows() && m.C.rows() > 0;

  try {
    check_mesh_arrays(m, "mesh");
  } catch (const Error& e) {
    r.problems.push_back({"inconsistent_arrays", e.what(), 1, "", {}});
    return r;
  }

  const std::vector<int> nonfinite = non_finite_vertices(m.V);
  {
    bool any = false;
    for (Eigen::Index i = 0; i < m.V.rows(); ++i) {
      if (!m.V.row(i).allFinite()) continue;
      if (!any) r.bbox_min = r.bbox_max = m.V.row(i).transpose();
      r.bbox_min = r.bbox_min.cwiseMin(m.V.row(i).transpose());
      r.bbox_max = r.bbox_max.cwiseMax(m.V.row(i).transpose());
      any = true;
    }
    r.diagonal = any ? (r.bbox_max - r.bbox_min).norm() : 0.0;
  }
  if (!nonfinite.empty())
    r.problems.push_back({"non_finite_coordinates",
                          fmt::format("NaN or infinite coordinate at {} vertex{} (first: {})", nonfinite.size(),
                                      nonfinite.size() == 1 ? "" : "es", list_of(nonfinite)),
                          static_cast<int>(nonfinite.size()), "vertex", head(nonfinite)});
  if (r.num_faces == 0) {
    r.problems.push_back({"no_faces", "no faces", 0, "", {}});
    return r;
  }

  const EdgeTopology t = edge_topology(m.F);
  r.num_edges = static_cast<int>(t.E.rows());
  for (const auto& ef : t.edge_faces) r.num_boundary_edges += ef.size() == 1;
  r.num_boundary_loops = static_cast<int>(boundary_loops(m.F).size());
  const Eigen::VectorXi comp = connected_components(m.F, &r.num_components);
  r.component_sizes.assign(static_cast<size_t>(r.num_components), 0);
  for (Eigen::Index f = 0; f < comp.size(); ++f) ++r.component_sizes[static_cast<size_t>(comp[f])];

  const std::vector<int> zero = zero_area_faces(m.V, m.F);
  if (!zero.empty())
    r.problems.push_back({"zero_area_faces",
                          fmt::format("zero-area face{}: {} (first: {})", zero.size() == 1 ? "" : "s",
                                      zero.size(), list_of(zero)),
                          static_cast<int>(zero.size()), "face", head(zero)});
  const auto dup_f = duplicate_faces(m.F);
  if (!dup_f.empty()) {
    std::vector<int> later;
    for (const auto& d : dup_f) later.push_back(d[1]);
    r.problems.push_back({"duplicate_faces",
                          fmt::format("duplicate face{}: {} (first: face {} repeats face {})",
                                      dup_f.size() == 1 ? "" : "s", dup_f.size(), dup_f[0][1], dup_f[0][0]),
                          static_cast<int>(dup_f.size()), "face", head(later)});
  }
  std::vector<int> nm_edges;
  size_t nm_count = 0;
  size_t first_nm_faces = 0;
  for (size_t e = 0; e < t.edge_faces.size(); ++e)
    if (t.edge_faces[e].size() > 2) {
      if (nm_count == 0) first_nm_faces = t.edge_faces[e].size();
      if (nm_count < static_cast<size_t>(kMaxListedIndices)) {
        nm_edges.push_back(t.E(static_cast<Eigen::Index>(e), 0));
        nm_edges.push_back(t.E(static_cast<Eigen::Index>(e), 1));
      }
      ++nm_count;
    }
  if (nm_count > 0)
    r.problems.push_back({"non_manifold_edges",
                          fmt::format("non-manifold edge{}: {} (first: edge {}-{} shared by {} faces)",
                                      nm_count == 1 ? "" : "s", nm_count, nm_edges[0], nm_edges[1],
                                      first_nm_faces),
                          static_cast<int>(nm_count), "edge", nm_edges});
  const std::vector<int> nm_v = non_manifold_vertices(m.F, r.num_vertices);
  if (!nm_v.empty())
    r.problems.push_back({"non_manifold_vertices",
                          fmt::format("non-manifold vert{}: {} (first: {})", nm_v.size() == 1 ? "ex" : "ices",
                                      nm_v.size(), list_of(nm_v)),
                          static_cast<int>(nm_v.size()), "vertex", head(nm_v)});
  const auto dup_v = duplicate_vertices(m.V);
  if (!dup_v.empty()) {
    size_t extra = 0;
    for (const auto& g : dup_v) extra += g.size() - 1;
    std::vector<int> firsts;
    for (size_t i = 0; i < std::min<size_t>(dup_v.size(), kMaxListedIndices / 2); ++i) {
      firsts.push_back(dup_v[i][0]);
      firsts.push_back(dup_v[i][1]);
    }
    r.problems.push_back({"duplicate_vertices",
                          fmt::format("duplicate vert{}: {} at an already used position (first: {} "
                                      "and {} coincide)",
                                      extra == 1 ? "ex" : "ices", extra, dup_v[0][0], dup_v[0][1]),
                          static_cast<int>(extra), "vertex", firsts});
  }
  const std::vector<int> unref = unreferenced_vertices(m.F, r.num_vertices);
  if (!unref.empty())
    r.problems.push_back({"unreferenced_vertices",
                          fmt::format("unreferenced vert{}: {} (first: {})", unref.size() == 1 ? "ex" : "ices",
                                      unref.size(), list_of(unref)),
                          static_cast<int>(unref.size()), "vertex", head(unref)});
  if (r.num_components > 1) {
    std::vector<int> first_faces;
    std::vector<char> seen(static_cast<size_t>(r.num_components), 0);
    for (Eigen::Index f = 0; f < comp.size() && first_faces.size() < static_cast<size_t>(kMaxListedIndices); ++f)
      if (!seen[static_cast<size_t>(comp[f])]) {
        seen[static_cast<size_t>(comp[f])] = 1;
        first_faces.push_back(static_cast<int>(f));
      }
    r.problems.push_back({"multiple_components",
                          fmt::format("{} connected components (faces per component: {}; first faces: {})",
                                      r.num_components, list_of(r.component_sizes, 5), list_of(first_faces, 5)),
                          r.num_components, "face", first_faces});
  }
  return r;
}

void check_mesh_usable(const Mesh& mesh, const std::string& context, const UsableOptions& options) {
  check_mesh_arrays(mesh, context.c_str());
  const MeshReport r = validate_mesh(mesh);
  for (const auto& p : r.problems) {
    if (p.id == "non_finite_coordinates" || p.id == "no_faces")
      throw InvalidInput(fmt::format("{}: {}", context, p.message));
    if (p.id == "non_manifold_edges" || p.id == "non_manifold_vertices" || p.id == "zero_area_faces" ||
        p.id == "duplicate_faces")
      throw TopologyError(fmt::format("{}: {}; repair the mesh first (e.g. MeshLab: Cleaning and Repairing)",
                                      context, p.message));
    if (p.id == "multiple_components" && !options.allow_multiple_components)
      throw TopologyError(fmt::format("{}: {}", context, p.message));
  }
}

void check_finite_coordinates(const Mesh& mesh, const std::string& file) {
  const std::vector<int> bad = non_finite_vertices(mesh.V);
  if (bad.empty()) return;
  const int v = bad[0];
  throw InvalidInput(fmt::format("{}: NaN or infinite coordinate at {} vert{} (first: {} = ({}, {}, {})); fix or "
                                 "remove those vertices (`dragd3d info {}` lists them)",
                                 file, bad.size(), bad.size() == 1 ? "ex" : "ices", v, mesh.V(v, 0), mesh.V(v, 1),
                                 mesh.V(v, 2), file));
}

std::vector<std::string> check_mesh_editable(const Mesh& mesh, const std::string& file) {
  check_mesh_arrays(mesh, file.c_str());
  check_finite_coordinates(mesh, file);
  const auto dup = duplicate_faces(mesh.F);
  if (!dup.empty())
    throw TopologyError(fmt::format(
        "{}: {} duplicate face{} (first: face {} repeats face {}, vertices {} {} {}); remove them first (MeshLab: "
        "Cleaning and Repairing > Remove Duplicate Faces; Blender: Merge by Distance)",
        file, dup.size(), dup.size() == 1 ? "" : "s", dup[0][1], dup[0][0], mesh.F(dup[0][0], 0),
        mesh.F(dup[0][0], 1), mesh.F(dup[0][0], 2)));
  std::vector<std::string> warnings;
  const std::vector<std::array<int, 2>> fins = non_manifold_edges(mesh.F);
  if (!fins.empty())
    warnings.push_back(fmt::format("{}: {} edges have three or more faces (the edge {}-{} first); the regulariser's "
                                   "neighbours and the boundary are those of a manifold mesh there",
                                   file, fins.size(), fins[0][0], fins[0][1]));
  return warnings;
}

}  // namespace dragd3d
