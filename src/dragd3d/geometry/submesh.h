// Region-of-influence (ROI) sub-mesh extraction: faces of a mesh → a standalone sub-mesh with
// index maps both ways, its boundary (the vertices it shares with the rest of the mesh) and the
// faces touching that boundary.
#pragma once

#include <Eigen/Core>
#include <vector>

namespace dragd3d {

struct SubMesh {
  Eigen::MatrixXd V;                 ///< #Vs×3 positions of the ROI's vertices
  Eigen::MatrixXi F;                 ///< #Fs×3 ROI faces, in sub-mesh vertex indices
  Eigen::VectorXi vertex_to_full;    ///< #Vs: full-mesh index of each sub-mesh vertex
  Eigen::VectorXi face_to_full;      ///< #Fs: full-mesh index of each sub-mesh face
  Eigen::VectorXi vertex_from_full;  ///< #V: sub-mesh index of each full vertex, -1 outside
  Eigen::VectorXi face_from_full;    ///< #F: sub-mesh index of each full face, -1 outside
  /// Sub-mesh indices of ROI vertices shared with a face outside the ROI (sorted). Empty when the
  /// ROI is a whole component.
  std::vector<int> boundary_vertices;
  /// Sub-mesh indices of ROI faces with a corner in boundary_vertices (sorted).
  std::vector<int> boundary_faces;
  int dropped_components = 0;        ///< components left out by keep_component_of
};

/// Extracts the sub-mesh of `faces` (full-mesh face indices; duplicates ignored).
/// When `keep_component_of` is non-empty, only the edge-connected components of the ROI that
/// contain one of those faces are kept (the rest are counted in dropped_components).
/// \throw InvalidInput on an empty ROI, an out-of-range index, or when `keep_component_of` names
/// a face outside the ROI.
SubMesh extract_submesh(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F,
                        const std::vector<int>& faces,
                        const std::vector<int>& keep_component_of = {});

}  // namespace dragd3d
