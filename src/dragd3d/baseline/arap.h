// The ARAP baseline (DESIGN §2 baseline/): CGAL's Surface_mesh_deformation, as-rigid-as-possible
// (Sorkine & Alexa 2007) or its smooth-rotation-enhanced variant (SR-ARAP, Levi & Gotsman 2014),
// on the same region of influence and handles as a DragD3D edit. CGAL stays inside arap.cpp
// (its -frounding-math and heavy headers do not reach the rest of the code).
#pragma once

#include <Eigen/Core>
#include <vector>

#include "dragd3d/mesh/mesh.h"

namespace dragd3d {

enum class ArapMode { SreArap, Arap };

struct ArapOptions {
  ArapMode mode = ArapMode::SreArap;
  int iterations = 50;        ///< maximum local/global iterations
  double tolerance = 1e-6;    ///< stop when the relative energy change falls below this
  double sre_alpha = 0.02;    ///< SR-ARAP rotation smoothness (CGAL's default), scaled by the
                              ///< ROI area as CGAL expects
};

/// Deforms the region `roi_faces` of `mesh` so that each `control_vertices[k]` reaches
/// `targets.row(k)`: the ROI's boundary (vertices shared with faces outside the ROI) is fixed,
/// control vertices are CGAL control vertices, the other ROI vertices are free.
/// `roi_faces` indices into mesh.F (empty: all faces, i.e. nothing fixed but the controls),
/// `control_vertices` indices into mesh.V (each a corner of an ROI face, not on the ROI's
/// boundary), `targets` #controls×3 in mesh units.
/// Returns #V×3: vertices outside the ROI and its boundary bit-identical to mesh.V, controls
/// exactly at their targets.
/// \throw InvalidInput on bad indices/shapes, a control on the ROI boundary, or a non-finite
/// target; TopologyError when the ROI (with its one-ring) is not a manifold CGAL can hold;
/// SolverError when CGAL's factorisation fails.
Eigen::MatrixXd arap_deform(const Mesh& mesh, const std::vector<int>& roi_faces,
                            const std::vector<int>& control_vertices, const Eigen::MatrixXd& targets,
                            const ArapOptions& options = {});

}  // namespace dragd3d
