#include "dragd3d/geometry/operators.h"

#include <Eigen/Geometry>
#include <cmath>
#include <vector>

#include "dragd3d/core/check.h"

namespace dragd3d {

namespace {

void check_mesh(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F, const char* fn) {
  DRAGD3D_CHECK(V.cols() == 3, "{}: V must have shape [#V, 3], got [{}, {}]", fn, V.rows(), V.cols());
  DRAGD3D_CHECK(F.cols() == 3, "{}: F must have shape [#F, 3], got [{}, {}]", fn, F.rows(), F.cols());
  DRAGD3D_CHECK(F.rows() > 0, "{}: F is empty", fn);
  for (Eigen::Index f = 0; f < F.rows(); ++f)
    for (int c = 0; c < 3; ++c)
      DRAGD3D_CHECK(F(f, c) >= 0 && F(f, c) < V.rows(),
                    "{}: F({}, {}) = {} is out of range (mesh has {} vertices)", fn, f, c, F(f, c),
                    V.rows());
}

Eigen::Vector3d corner(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F, Eigen::Index f, int c) {
  return V.row(F(f, c)).transpose();
}

// A face is degenerate when its area is tiny relative to its longest edge squared: a
// scale-free test, so a mesh scaled by 1e-8 or 1e8 is judged the same.
bool degenerate(double twice_area, double longest_edge_sq) {
  return !(twice_area > 1e-12 * longest_edge_sq) || !std::isfinite(twice_area);
}

}  // namespace

SparseMatrixd gradient_operator(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F) {
  check_mesh(V, F, "gradient_operator");
  const Eigen::Index m = F.rows();
  std::vector<Eigen::Triplet<double>> triplets;
  triplets.reserve(static_cast<size_t>(m) * 9);
  for (Eigen::Index f = 0; f < m; ++f) {
    const Eigen::Vector3d p[3] = {corner(V, F, f, 0), corner(V, F, f, 1), corner(V, F, f, 2)};
    const Eigen::Vector3d cross = (p[1] - p[0]).cross(p[2] - p[0]);
    const double twice_area = cross.norm();
    const double longest = std::max({(p[1] - p[0]).squaredNorm(), (p[2] - p[1]).squaredNorm(),
                                     (p[0] - p[2]).squaredNorm()});
    DRAGD3D_CHECK(!degenerate(twice_area, longest),
                  "gradient_operator: face {} has zero area (vertices {}, {}, {})", f, F(f, 0),
                  F(f, 1), F(f, 2));
    const Eigen::Vector3d n = cross / twice_area;
    // Hat function i's gradient is n × e_i / (2A), e_i the edge opposite corner i (ccw).
    for (int i = 0; i < 3; ++i) {
      const Eigen::Vector3d e = p[(i + 2) % 3] - p[(i + 1) % 3];
      const Eigen::Vector3d g = n.cross(e) / twice_area;
      for (int k = 0; k < 3; ++k) triplets.emplace_back(3 * f + k, F(f, i), g[k]);
    }
  }
  SparseMatrixd G(3 * m, V.rows());
  G.setFromTriplets(triplets.begin(), triplets.end());
  return G;
}

Eigen::VectorXd face_areas(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F) {
  check_mesh(V, F, "face_areas");
  Eigen::VectorXd a(F.rows());
  for (Eigen::Index f = 0; f < F.rows(); ++f)
    a[f] = 0.5 * (corner(V, F, f, 1) - corner(V, F, f, 0)).cross(corner(V, F, f, 2) - corner(V, F, f, 0)).norm();
  return a;
}

Eigen::MatrixXd face_normals(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F) {
  check_mesh(V, F, "face_normals");
  Eigen::MatrixXd N(F.rows(), 3);
  for (Eigen::Index f = 0; f < F.rows(); ++f) {
    const Eigen::Vector3d c = (corner(V, F, f, 1) - corner(V, F, f, 0)).cross(corner(V, F, f, 2) - corner(V, F, f, 0));
    const double len = c.norm();
    N.row(f) = len > 0 ? Eigen::RowVector3d(c.transpose() / len) : Eigen::RowVector3d::Zero();
  }
  return N;
}

Eigen::VectorXd mass_matrix_diagonal(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F) {
  const Eigen::VectorXd a = face_areas(V, F);
  Eigen::VectorXd A(3 * a.size());
  for (Eigen::Index f = 0; f < a.size(); ++f) A.segment<3>(3 * f).setConstant(a[f]);
  return A;
}

SparseMatrixd cotangent_laplacian(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F) {
  check_mesh(V, F, "cotangent_laplacian");
  // Computed from the cotangent formula, independently of ∇ᵀA∇ (the tests compare the two):
  // L_ij = −(cot α_ij + cot β_ij)/2 over the angles opposite edge ij.
  std::vector<Eigen::Triplet<double>> triplets;
  triplets.reserve(static_cast<size_t>(F.rows()) * 12);
  for (Eigen::Index f = 0; f < F.rows(); ++f) {
    const Eigen::Vector3d p[3] = {corner(V, F, f, 0), corner(V, F, f, 1), corner(V, F, f, 2)};
    const double twice_area = (p[1] - p[0]).cross(p[2] - p[0]).norm();
    const double longest = std::max({(p[1] - p[0]).squaredNorm(), (p[2] - p[1]).squaredNorm(),
                                     (p[0] - p[2]).squaredNorm()});
    DRAGD3D_CHECK(!degenerate(twice_area, longest),
                  "cotangent_laplacian: face {} has zero area (vertices {}, {}, {})", f, F(f, 0),
                  F(f, 1), F(f, 2));
    for (int c = 0; c < 3; ++c) {
      const int i = (c + 1) % 3, j = (c + 2) % 3;
      // cot of the angle at corner c = (u·v) / |u×v|.
      const double w = 0.5 * (p[i] - p[c]).dot(p[j] - p[c]) / twice_area;
      const int vi = F(f, i), vj = F(f, j);
      triplets.emplace_back(vi, vj, -w);
      triplets.emplace_back(vj, vi, -w);
      triplets.emplace_back(vi, vi, w);
      triplets.emplace_back(vj, vj, w);
    }
  }
  SparseMatrixd L(V.rows(), V.rows());
  L.setFromTriplets(triplets.begin(), triplets.end());
  return L;
}

}  // namespace dragd3d
