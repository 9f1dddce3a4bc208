// Edit metrics on analytic cases: a uniform scale, a rigid motion, a shear with known singular
// values, a reflection (every face flipped), two triangles moved to cross, closed meshes scaled
// (volume change s³ − 1), a vertex outside the region moved, and mismatched meshes.
#include "dragd3d/metrics/edit_metrics.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>

#include "dragd3d/core/error.h"
#include "support/mesh_gen.h"

namespace dragd3d {
namespace {

constexpr double kTol = 1e-9;

struct TriMesh {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
};

TriMesh sphere() {
  TriMesh m;
  test::sphere_mesh(2, m.V, m.F);
  return m;
}

TriMesh grid() {
  TriMesh m;
  test::grid_mesh(4, 4, m.V, m.F);
  return m;
}

/// A regular-ish tetrahedron, faces outward ccw.
TriMesh tetrahedron() {
  TriMesh m;
  m.V.resize(4, 3);
  m.V << 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1;
  m.F.resize(4, 3);
  m.F << 0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3;
  return m;
}

/// The unit cube, 12 triangles, outward ccw.
TriMesh cube() {
  TriMesh m;
  m.V.resize(8, 3);
  m.V << 0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0, 0, 0, 1, 1, 0, 1, 1, 1, 1, 0, 1, 1;
  m.F.resize(12, 3);
  m.F << 0, 2, 1, 0, 3, 2,  // z = 0 (normal −z)
      4, 5, 6, 4, 6, 7,     // z = 1
      0, 1, 5, 0, 5, 4,     // y = 0
      3, 7, 6, 3, 6, 2,     // y = 1
      0, 4, 7, 0, 7, 3,     // x = 0
      1, 2, 6, 1, 6, 5;     // x = 1
  return m;
}

Eigen::MatrixXd transform(const Eigen::MatrixXd& V, const Eigen::Matrix3d& A, const Eigen::RowVector3d& t) {
  return (V * A.transpose()).rowwise() + t;
}

std::vector<int> all_faces(const TriMesh& m) {
  std::vector<int> f(static_cast<size_t>(m.F.rows()));
  for (size_t i = 0; i < f.size(); ++i) f[i] = static_cast<int>(i);
  return f;
}

TEST(EditMetrics, UniformScale) {
  const TriMesh m = sphere();
  const double s = 1.5;
  const Eigen::MatrixXd V1 = m.V * s;
  const EditMetrics r = compute_edit_metrics(m.V, m.F, V1, m.F);
  EXPECT_EQ(r.region_faces, m.F.rows());
  EXPECT_EQ(r.degenerate_faces, 0);
  EXPECT_NEAR(r.sigma_max.min, s, kTol);
  EXPECT_NEAR(r.sigma_max.max, s, kTol);
  EXPECT_NEAR(r.sigma_min.min, s, kTol);
  EXPECT_NEAR(r.sigma_min.max, s, kTol);
  EXPECT_NEAR(r.area_distortion.mean, s * s - 1, kTol);
  EXPECT_NEAR(r.area_distortion.p95, s * s - 1, kTol);
  EXPECT_NEAR(r.conformal_distortion.mean, 1, kTol);
  EXPECT_NEAR(r.conformal_distortion.p95, 1, kTol);
  EXPECT_EQ(r.flipped_faces, 0);
  EXPECT_TRUE(r.closed);
  ASSERT_TRUE(r.volume_change);
  EXPECT_NEAR(*r.volume_change, s * s * s - 1, 1e-12);
  ASSERT_TRUE(r.self_intersections_created);
  EXPECT_EQ(*r.self_intersections_before, 0);
  EXPECT_EQ(*r.self_intersections_after, 0);
  EXPECT_EQ(*r.self_intersections_created, 0);
  EXPECT_FALSE(r.max_handle_error);
  EXPECT_EQ(r.outside_vertices, 0);  // the whole mesh is the region
}

TEST(EditMetrics, RigidMotionIsAnIsometry) {
  const TriMesh m = sphere();
  const Eigen::Matrix3d R = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  const Eigen::RowVector3d t(0.3, -1.2, 2.0);
  const Eigen::MatrixXd V1 = transform(m.V, R, t);
  MetricsOptions opt;
  opt.rigid_faces = {0, 5, 17, 100};
  MetricsHandle hv;
  hv.vertex = 3;
  hv.target = R * m.V.row(3).transpose() + t.transpose();
  MetricsHandle hf;
  hf.face = 10;
  hf.barycentric = Eigen::Vector3d(0.2, 0.3, 0.5);
  Eigen::Vector3d p = Eigen::Vector3d::Zero();
  for (int k = 0; k < 3; ++k) p += hf.barycentric[k] * m.V.row(m.F(10, k)).transpose();
  hf.target = R * p + t.transpose();
  opt.handles = {hv, hf};
  const EditMetrics r = compute_edit_metrics(m.V, m.F, V1, m.F, opt);
  EXPECT_NEAR(r.sigma_max.max, 1, kTol);
  EXPECT_NEAR(r.sigma_min.min, 1, kTol);
  EXPECT_NEAR(r.area_distortion.max, 0, kTol);
  EXPECT_NEAR(r.conformal_distortion.max, 1, kTol);
  ASSERT_TRUE(r.rigid_max_isometry_deviation);
  EXPECT_NEAR(*r.rigid_max_isometry_deviation, 0, kTol);
  EXPECT_EQ(r.rigid_faces, 4);
  ASSERT_TRUE(r.max_handle_error);
  EXPECT_NEAR(*r.max_handle_error, 0, 1e-12);
  EXPECT_NEAR(*r.mean_handle_error_pct, 0, 1e-10);
  EXPECT_EQ(r.flipped_faces, 0);
  EXPECT_NEAR(*r.volume_change, 0, 1e-12);
}

TEST(EditMetrics, HandleErrorIsDistanceToTargetInPercentOfDiagonal) {
  const TriMesh m = grid();  // unit square: diagonal √2
  MetricsOptions opt;
  MetricsHandle a, b;
  a.vertex = 0;
  a.target = m.V.row(0).transpose() + Eigen::Vector3d(0, 0, 0.3);
  b.face = 2;
  b.barycentric = Eigen::Vector3d(1.0 / 3, 1.0 / 3, 1.0 / 3);
  b.target = (m.V.row(m.F(2, 0)) + m.V.row(m.F(2, 1)) + m.V.row(m.F(2, 2))).transpose() / 3 + Eigen::Vector3d(0.1, 0, 0);
  opt.handles = {a, b};
  const EditMetrics r = compute_edit_metrics(m.V, m.F, m.V, m.F, opt);
  EXPECT_NEAR(r.diagonal, std::sqrt(2.0), kTol);
  EXPECT_NEAR(*r.max_handle_error, 0.3, kTol);
  EXPECT_NEAR(*r.mean_handle_error, 0.2, kTol);
  EXPECT_NEAR(*r.max_handle_error_pct, 30 / std::sqrt(2.0), 1e-9);
  EXPECT_NEAR(*r.mean_handle_error_pct, 20 / std::sqrt(2.0), 1e-9);
}

TEST(EditMetrics, ShearHasKnownSingularValues) {
  const TriMesh m = grid();
  const double k = 0.5;
  Eigen::Matrix3d A = Eigen::Matrix3d::Identity();
  A(0, 1) = k;  // x += k·y: in the plane, [[1, k], [0, 1]]
  const Eigen::MatrixXd V1 = transform(m.V, A, Eigen::RowVector3d::Zero());
  // AᵀA = [[1, k], [k, 1 + k²]]: σ1,2 = (√(k² + 4) ± k)/2, σ1σ2 = det A = 1.
  const double s1 = (std::sqrt(k * k + 4) + k) / 2, s2 = (std::sqrt(k * k + 4) - k) / 2;
  MetricsOptions opt;
  opt.rigid_faces = all_faces(m);
  const EditMetrics r = compute_edit_metrics(m.V, m.F, V1, m.F, opt);
  EXPECT_NEAR(r.sigma_max.min, s1, kTol);
  EXPECT_NEAR(r.sigma_max.max, s1, kTol);
  EXPECT_NEAR(r.sigma_min.min, s2, kTol);
  EXPECT_NEAR(r.sigma_min.max, s2, kTol);
  EXPECT_NEAR(r.area_distortion.max, 0, kTol);
  EXPECT_NEAR(r.conformal_distortion.mean, s1 / s2, kTol);
  EXPECT_NEAR(r.conformal_distortion.p95, s1 / s2, kTol);
  // ‖AᵀA − I‖_F = ‖[[0, k], [k, k²]]‖_F, the same in any in-plane frame.
  EXPECT_NEAR(*r.rigid_max_isometry_deviation, std::sqrt(2 * k * k + k * k * k * k), kTol);
  EXPECT_EQ(r.flipped_faces, 0);
  EXPECT_FALSE(r.closed);
  EXPECT_FALSE(r.volume_change);

  // The raw per-face values agree.
  Eigen::VectorXd iso;
  const Eigen::MatrixXd sigma = deformation_singular_values(m.V, V1, m.F, &iso);
  ASSERT_EQ(sigma.rows(), m.F.rows());
  for (Eigen::Index f = 0; f < sigma.rows(); ++f) {
    EXPECT_NEAR(sigma(f, 0), s1, kTol);
    EXPECT_NEAR(sigma(f, 1), s2, kTol);
  }
}

TEST(EditMetrics, ReflectionFlipsEveryFace) {
  const TriMesh m = grid();
  const Eigen::Matrix3d A = Eigen::Vector3d(-1, 1, 1).asDiagonal();
  const EditMetrics r = compute_edit_metrics(m.V, m.F, transform(m.V, A, Eigen::RowVector3d::Zero()), m.F);
  EXPECT_EQ(r.flipped_faces, m.F.rows());
  EXPECT_EQ(r.flipped, all_faces(m));
  EXPECT_NEAR(r.sigma_max.max, 1, kTol);  // still an isometry of each face
  EXPECT_NEAR(r.sigma_min.min, 1, kTol);
}

TEST(EditMetrics, TwoTrianglesMovedToCrossCreateOneIntersection) {
  TriMesh m;
  m.V.resize(6, 3);
  // A triangle in z = 0 and a vertical one (in x = 0.25) above it.
  m.V << 0, 0, 0, 1, 0, 0, 0, 1, 0,  //
      0.25, -0.5, 0.5, 0.25, 1.0, 0.5, 0.25, 0.25, 1.5;
  m.F.resize(2, 3);
  m.F << 0, 1, 2, 3, 4, 5;
  Eigen::MatrixXd V1 = m.V;
  V1.bottomRows(3).col(2).array() -= 1.0;  // now crossing z = 0 over the first triangle
  const EditMetrics r = compute_edit_metrics(m.V, m.F, V1, m.F);
  ASSERT_TRUE(r.self_intersections_created) << r.self_intersections_skipped;
  EXPECT_EQ(*r.self_intersections_before, 0);
  EXPECT_EQ(*r.self_intersections_after, 1);
  EXPECT_EQ(*r.self_intersections_created, 1);
  ASSERT_EQ(r.created_pairs.size(), 1u);
  EXPECT_EQ(r.created_pairs[0], (std::array<int, 2>{0, 1}));
  EXPECT_FALSE(r.closed);
  EXPECT_EQ(r.flipped_faces, 0);

  // Moving them apart again: the pair is in "before" of that edit, none created.
  const EditMetrics back = compute_edit_metrics(V1, m.F, m.V, m.F);
  EXPECT_EQ(*back.self_intersections_before, 1);
  EXPECT_EQ(*back.self_intersections_after, 0);
  EXPECT_EQ(*back.self_intersections_created, 0);
}

TEST(EditMetrics, NonManifoldMeshSkipsSelfIntersectionsOnly) {
  TriMesh m;
  m.V.resize(5, 3);
  m.V << 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, -1, 0, 0, 0, 1;
  m.F.resize(3, 3);
  m.F << 0, 1, 2, 1, 0, 3, 0, 1, 4;  // three faces on edge (0, 1)
  const EditMetrics r = compute_edit_metrics(m.V, m.F, m.V * 3.0, m.F);
  EXPECT_FALSE(r.self_intersections_after);
  EXPECT_NE(r.self_intersections_skipped.find("face 2"), std::string::npos) << r.self_intersections_skipped;
  EXPECT_TRUE(r.to_json()["self_intersections"]["created"].is_null());
  EXPECT_FALSE(r.closed);
  EXPECT_NEAR(r.area_distortion.mean, 8, kTol);
}

TEST(EditMetrics, ClosedMeshesScaledChangeVolumeByCubeOfScale) {
  for (const TriMesh& m : {tetrahedron(), cube()}) {
    for (double s : {2.0, 0.5}) {
      const Eigen::RowVector3d c = m.V.colwise().mean();
      const Eigen::MatrixXd V1 = ((m.V.rowwise() - c) * s).rowwise() + c;
      const EditMetrics r = compute_edit_metrics(m.V, m.F, V1, m.F);
      ASSERT_TRUE(r.closed);
      EXPECT_GT(*r.volume_before, 0);
      EXPECT_NEAR(*r.volume_after, s * s * s * *r.volume_before, 1e-12);
      EXPECT_NEAR(*r.volume_change, s * s * s - 1, 1e-12);
      EXPECT_NEAR(r.sigma_max.mean, s, kTol);
      EXPECT_NEAR(r.area_distortion.mean, std::abs(s * s - 1), kTol);
    }
  }
  EXPECT_NEAR(signed_volume(cube().V, cube().F), 1.0, 1e-15);
  EXPECT_NEAR(signed_volume(tetrahedron().V, tetrahedron().F), 1.0 / 6, 1e-15);
}

TEST(EditMetrics, VertexOutsideRegionMovedIsReported) {
  const TriMesh m = grid();
  MetricsOptions opt;
  for (Eigen::Index f = 0; f < m.F.rows(); ++f) {
    double cx = 0;
    for (int k = 0; k < 3; ++k) cx += m.V(m.F(f, k), 0) / 3;
    if (cx < 0.5) opt.region_faces.push_back(static_cast<int>(f));
  }
  int far = -1;  // the vertex (1, 1): no corner of a region face
  (m.V.rowwise() - Eigen::RowVector3d(1, 1, 0)).rowwise().squaredNorm().minCoeff(&far);
  Eigen::MatrixXd V1 = m.V;
  V1.row(far) += Eigen::RowVector3d(0, 0.4, 0.3);

  const EditMetrics same = compute_edit_metrics(m.V, m.F, m.V, m.F, opt);
  EXPECT_GT(same.outside_vertices, 0);
  EXPECT_EQ(same.outside_moved, 0);
  EXPECT_EQ(same.max_outside_displacement, 0.0);
  EXPECT_EQ(same.max_outside_vertex, -1);

  const EditMetrics r = compute_edit_metrics(m.V, m.F, V1, m.F, opt);
  EXPECT_EQ(r.region_faces, static_cast<int>(opt.region_faces.size()));
  EXPECT_EQ(r.outside_vertices, same.outside_vertices);
  EXPECT_EQ(r.outside_moved, 1);
  EXPECT_NEAR(r.max_outside_displacement, 0.5, kTol);
  EXPECT_EQ(r.max_outside_vertex, far);
  // The faces around the moved vertex are outside the region: the region is undistorted.
  EXPECT_NEAR(r.area_distortion.max, 0, kTol);
  EXPECT_NEAR(r.conformal_distortion.max, 1, kTol);
  const nlohmann::json j = r.to_json();
  EXPECT_EQ(j["outside_region"]["vertex"], far);
  EXPECT_NEAR(j["outside_region"]["max_displacement"].get<double>(), 0.5, kTol);
}

TEST(EditMetrics, MismatchedMeshesAreInvalidInput) {
  const TriMesh m = grid();
  Eigen::MatrixXd V_more(m.V.rows() + 1, 3);
  V_more << m.V, Eigen::RowVector3d(2, 2, 2);
  try {
    compute_edit_metrics(m.V, m.F, V_more, m.F);
    FAIL() << "expected InvalidInput";
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("vertex counts differ"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find(std::to_string(m.V.rows() + 1)), std::string::npos) << e.what();
  }
  const Eigen::MatrixXi F_less = m.F.topRows(m.F.rows() - 1);
  try {
    compute_edit_metrics(m.V, m.F, m.V, F_less);
    FAIL() << "expected InvalidInput";
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("face counts differ"), std::string::npos) << e.what();
  }
  Eigen::MatrixXi F_other = m.F;
  F_other.row(3) = F_other.row(3).reverse().eval();
  EXPECT_THROW(compute_edit_metrics(m.V, m.F, m.V, F_other), InvalidInput);
  MetricsOptions bad;
  bad.region_faces = {0, static_cast<int>(m.F.rows())};
  EXPECT_THROW(compute_edit_metrics(m.V, m.F, m.V, m.F, bad), InvalidInput);
  MetricsOptions bad_handle;
  bad_handle.handles.push_back(MetricsHandle{static_cast<int>(m.V.rows()), -1, {1, 0, 0}, {0, 0, 0}});
  EXPECT_THROW(compute_edit_metrics(m.V, m.F, m.V, m.F, bad_handle), InvalidInput);
}

TEST(EditMetrics, JsonHasEveryGroupAndNullsWhereAbsent) {
  const TriMesh m = grid();
  const nlohmann::json j = compute_edit_metrics(m.V, m.F, m.V * 2.0, m.F).to_json();
  for (const char* key : {"vertices", "faces", "region_faces", "diagonal", "handle_error", "flipped_faces", "distortion",
                          "rigid", "self_intersections", "volume", "outside_region"})
    EXPECT_TRUE(j.contains(key)) << key;
  EXPECT_TRUE(j["handle_error"].is_null());
  EXPECT_TRUE(j["volume"]["change"].is_null());
  EXPECT_FALSE(j["volume"]["closed"].get<bool>());
  EXPECT_TRUE(j["rigid"]["max_isometry_deviation"].is_null());
  EXPECT_NEAR(j["distortion"]["area"]["mean"].get<double>(), 3.0, kTol);
  EXPECT_EQ(j["self_intersections"]["created"], 0);
}

TEST(EditMetrics, CollapsedResultFaceHasInfiniteConformalDistortionAndJsonNull) {
  TriMesh m;
  m.V.resize(3, 3);
  m.V << 0, 0, 0, 1, 0, 0, 0, 1, 0;
  m.F.resize(1, 3);
  m.F << 0, 1, 2;
  Eigen::MatrixXd V1 = m.V;
  V1.row(2) << 0.5, 0, 0;  // onto the first edge
  MetricsOptions opt;
  opt.self_intersections = false;
  const EditMetrics r = compute_edit_metrics(m.V, m.F, V1, m.F, opt);
  EXPECT_NEAR(r.sigma_min.min, 0, kTol);
  EXPECT_TRUE(std::isinf(r.conformal_distortion.max));
  EXPECT_NEAR(r.area_distortion.max, 1, kTol);
  EXPECT_TRUE(r.to_json()["distortion"]["conformal"]["max"].is_null());
  EXPECT_EQ(r.self_intersections_skipped, "not requested");
}

}  // namespace
}  // namespace dragd3d
