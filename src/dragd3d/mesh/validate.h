// What is wrong with a mesh, said precisely: validate_mesh lists every problem with its count
// and first offending indices (what `dragd3d info` prints), and check_mesh_usable turns the
// problems the edit pipeline cannot live with into one clear exception.
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "dragd3d/mesh/mesh.h"

namespace dragd3d {

/// One kind of problem found in a mesh.
struct MeshProblem {
  std::string id;           ///< stable name: "non_manifold_edges", "zero_area_faces", ...
  std::string message;      ///< one line, e.g. "non-manifold edge: 1 (first: edge 0-1 in 3 faces)"
  int count = 0;            ///< how many offending elements
  std::string index_kind;   ///< what `first` indexes: "vertex", "face", "edge" (vertex pairs)
  std::vector<int> first;   ///< the first offending indices (edges: pairs, flattened)
};

/// Everything `dragd3d info` reports about a mesh.
struct MeshReport {
  int num_vertices = 0, num_faces = 0, num_polygons = 0, num_uvs = 0, num_normals = 0;
  int num_materials = 0, num_groups = 0;
  bool has_colours = false;
  Eigen::Vector3d bbox_min = Eigen::Vector3d::Zero(), bbox_max = Eigen::Vector3d::Zero();
  double diagonal = 0.0;  ///< of the finite vertices' bounding box
  int num_components = 0;
  std::vector<int> component_sizes;  ///< faces per component
  int num_boundary_loops = 0;
  int num_boundary_edges = 0;
  int num_edges = 0;
  std::vector<MeshProblem> problems;

  bool clean() const { return problems.empty(); }
  /// All problem messages on one line, joined by "; " ("no problems" when clean).
  std::string summary() const;
  /// The first problem with this id, or nullptr.
  const MeshProblem* find(const std::string& id) const;
};

/// How many offending indices a problem lists.
inline constexpr int kMaxListedIndices = 10;

/// Checks a mesh: array consistency, non-finite coordinates, zero-area faces, duplicate faces,
/// non-manifold edges and vertices, duplicate vertices (same position), unreferenced vertices,
/// several components. Boundary loops are counted, not a problem. Never throws on bad data.
MeshReport validate_mesh(const Mesh& mesh);

/// What check_mesh_usable tolerates.
struct UsableOptions {
  bool allow_multiple_components = true;  ///< the ROI extraction keeps the handles' component
};

/// Throws when the mesh cannot be edited: InvalidInput for inconsistent arrays or non-finite
/// coordinates; TopologyError for non-manifold edges/vertices, zero-area faces or duplicate
/// faces (and several components unless allowed). The message starts with `context` (usually
/// the file name) and names the first offending indices.
void check_mesh_usable(const Mesh& mesh, const std::string& context, const UsableOptions& options = {});

/// Refuses a mesh with a NaN or infinite coordinate before any work is done on it, as `dragd3d
/// info` reports it: "FILE: NaN or infinite coordinate at 2 vertices (first: 7 = (nan, 0, 1), ...)".
/// Every command that loads a mesh for work (edit, arap, render, metrics) calls it first.
/// \throw InvalidInput starting with `file`.
void check_finite_coordinates(const Mesh& mesh, const std::string& file);

/// What `dragd3d edit` (every front end's EditJob) and `dragd3d arap` require of a mesh
/// (docs/mesh.md "What an edit accepts"): finite coordinates (check_finite_coordinates) and no
/// duplicate face (the same three vertices twice: two sets of parameters for one triangle, and
/// its edges non-manifold), both refused; a non-manifold edge that is not from a duplicate face
/// (a fin) is accepted and returned as a warning (the regulariser takes every face on the edge as
/// a neighbour of the others; ARAP refuses a fin in its region, as CGAL's mesh cannot hold it).
/// \throw InvalidInput, TopologyError starting with `file` and naming the first faces.
std::vector<std::string> check_mesh_editable(const Mesh& mesh, const std::string& file);

}  // namespace dragd3d
