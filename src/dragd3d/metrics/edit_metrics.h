// Quality metrics of an edit (DESIGN §2 metrics; definitions in docs/metrics.md): a result mesh
// measured against its input — handle error, flipped faces, per-face distortion of the
// deformation, the rigid faces' deviation from an isometry, self-intersections before and after,
// volume change, and the largest displacement outside the region. Plain inputs (positions,
// faces, handle points, face lists), so any method's result can be measured: dragd3d's, ARAP's,
// another tool's. The app turns an edit specification into these inputs.
#pragma once

#include <Eigen/Core>
#include <array>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

namespace dragd3d {

/// A handle to measure: a source point on the input surface and its target (input frame, mesh
/// units). The source is vertex `vertex` when it is ≥ 0, otherwise the point with barycentric
/// weights `barycentric` (in F's corner order) on face `face`; on the result it is the same
/// vertex, or the same weights on the same face.
struct MetricsHandle {
  int vertex = -1;
  int face = -1;
  Eigen::Vector3d barycentric{1, 0, 0};
  Eigen::Vector3d target = Eigen::Vector3d::Zero();
};

/// What to measure besides the two meshes.
struct MetricsOptions {
  std::vector<MetricsHandle> handles;  ///< none: the handle errors are absent
  std::vector<int> region_faces;       ///< the region of influence (face indices; empty: all faces)
  std::vector<int> rigid_faces;        ///< the rigidity mask (face indices; empty: no rigid faces)
  bool self_intersections = true;      ///< false: skip the CGAL test (the largest cost on big meshes)
};

/// Mean, 95th percentile (nearest rank: the ⌈0.95·n⌉-th smallest value), min and max of a set
/// (all 0 for an empty set).
struct Summary {
  double mean = 0, p95 = 0, min = 0, max = 0;
};

/// The metrics of one result against its input. Lengths in mesh units; `_pct` values in % of the
/// input's bounding-box diagonal. Absent (std::nullopt, JSON null) where a metric does not apply.
struct EditMetrics {
  int num_vertices = 0, num_faces = 0, region_faces = 0, rigid_faces = 0;
  double diagonal = 0;  ///< the input's bounding-box diagonal

  // Handle error: ‖result point − target‖ per handle.
  int handles = 0;
  std::optional<double> max_handle_error, mean_handle_error;        ///< mesh units
  std::optional<double> max_handle_error_pct, mean_handle_error_pct;

  // Flipped faces: n_input · n_result < 0 (all faces).
  int flipped_faces = 0;
  std::vector<int> flipped;  ///< their indices (sorted)

  // Per-face distortion over the region (σ1 ≥ σ2 of each face's 3×2 deformation map J).
  int degenerate_faces = 0;        ///< region faces of zero area in the input (not measured)
  Summary sigma_max, sigma_min;    ///< σ1, σ2
  Summary area_distortion;         ///< |σ1σ2 − 1|
  Summary conformal_distortion;    ///< σ1/σ2 (+∞ where the result face collapsed; JSON null)

  // Rigid faces: max ‖JᵀJ − I‖_F over the rigidity mask.
  std::optional<double> rigid_max_isometry_deviation;
  int rigid_worst_face = -1;

  // Self-intersections (CGAL), as pairs of face indices (i < j).
  std::optional<int> self_intersections_before, self_intersections_after, self_intersections_created;
  std::vector<std::array<int, 2>> created_pairs;  ///< pairs in after that are not in before
  std::string self_intersections_skipped;         ///< why they are absent ("" when computed)

  // Volume (closed meshes only: every edge has exactly two faces).
  bool closed = false;
  std::optional<double> volume_before, volume_after, volume_change;  ///< signed; change relative

  // Displacement of the vertices that are no corner of a region face (must be 0).
  int outside_vertices = 0;
  int outside_moved = 0;                 ///< how many of them moved at all (bitwise)
  double max_outside_displacement = 0;   ///< mesh units
  int max_outside_vertex = -1;

  /// Every field, as documented in docs/metrics.md (non-finite numbers as null).
  nlohmann::json to_json() const;
};

/// Measures the result (V1, F1) against the input (V0, F0).
/// `V0`, `V1` #V×3 positions; `F0`, `F1` #F×3 triangles, which must be the same.
/// \throw InvalidInput when the vertex or face counts differ (the message names which), when the
/// faces differ, on out-of-range indices (faces, handles, region, rigid mask), or non-finite
/// positions.
EditMetrics compute_edit_metrics(const Eigen::MatrixXd& V0, const Eigen::MatrixXi& F0, const Eigen::MatrixXd& V1,
                                 const Eigen::MatrixXi& F1, const MetricsOptions& options = {});

/// The singular values σ1 ≥ σ2 of each face's deformation map: J (3×2) maps the input
/// triangle's 2-D local frame (x along its first edge, y in its plane) to the result triangle in
/// 3-D, J = [q1−q0, q2−q0] · [u1−u0, u2−u0]⁻¹. Returns #F×2; rows of zero-area input faces are
/// NaN. `isometry_deviation`, when given, receives ‖JᵀJ − I‖_F per face (#F, NaN likewise).
Eigen::MatrixXd deformation_singular_values(const Eigen::MatrixXd& V0, const Eigen::MatrixXd& V1,
                                            const Eigen::MatrixXi& F, Eigen::VectorXd* isometry_deviation = nullptr);

/// Signed volume enclosed by (V, F): Σ_f p0 · (p1 × p2) / 6 (positive for outward ccw faces;
/// meaningful for closed meshes only).
double signed_volume(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F);

}  // namespace dragd3d
