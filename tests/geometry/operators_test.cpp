// Differential operators on real meshes: L·1 = 0, L symmetric, L = ∇ᵀA∇ (L from the cotangent
// formula, independently), and the gradient of linear functions, at scales 1, 1e8 and 1e-8.
#include "dragd3d/geometry/operators.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include "dragd3d/core/error.h"
#include "dragd3d/geometry/jacobians.h"
#include "geometry_fixtures.h"

namespace dragd3d {
namespace {

double max_abs(SparseMatrixd m) {
  m.makeCompressed();
  return m.nonZeros() == 0 ? 0.0 : Eigen::Map<const Eigen::VectorXd>(m.valuePtr(), m.nonZeros()).cwiseAbs().maxCoeff();
}

class OperatorsOnMesh : public ::testing::TestWithParam<test::PropertyMesh> {};

TEST_P(OperatorsOnMesh, LaplacianProperties) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  if (!test::load_property_mesh(GetParam(), V, F)) GTEST_SKIP() << "skipped: " << GetParam().name << " not found";
  ASSERT_GE(F.rows(), 500);
  const SparseMatrixd L = cotangent_laplacian(V, F);
  const double diag_max = L.diagonal().cwiseAbs().maxCoeff();

  const Eigen::VectorXd L1 = L * Eigen::VectorXd::Ones(V.rows());
  EXPECT_LE(L1.cwiseAbs().maxCoeff() / diag_max, 1e-10) << "L·1 != 0";

  const SparseMatrixd asym = L - SparseMatrixd(L.transpose());
  EXPECT_LE(max_abs(asym) / diag_max, 1e-14) << "L not symmetric";

  const SparseMatrixd G = gradient_operator(V, F);
  const Eigen::VectorXd A = mass_matrix_diagonal(V, F);
  const SparseMatrixd GtAG = SparseMatrixd(G.transpose()) * A.asDiagonal() * G;
  const SparseMatrixd diff = L - GtAG;
  EXPECT_LE(max_abs(diff) / diag_max, 1e-10) << "L != ∇ᵀA∇";
}

TEST_P(OperatorsOnMesh, GradientOfLinearFunctionIsItsTangentialPart) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  if (!test::load_property_mesh(GetParam(), V, F)) GTEST_SKIP() << "skipped: " << GetParam().name << " not found";
  const Eigen::Vector3d a(0.3, -1.2, 0.7);
  const Eigen::VectorXd u = V * a;  // u(x) = a·x
  const Eigen::VectorXd gu = gradient_operator(V, F) * u;
  const Eigen::MatrixXd N = face_normals(V, F);
  double worst = 0;
  for (Eigen::Index f = 0; f < F.rows(); ++f) {
    const Eigen::Vector3d n = N.row(f).transpose();
    const Eigen::Vector3d expected = a - n * n.dot(a);
    worst = std::max(worst, (gu.segment<3>(3 * f) - expected).norm() / a.norm());
  }
  // Gradients scale as 1/s but a·x scales as s: the product is scale-free.
  EXPECT_LE(worst, 1e-8);
}

TEST_P(OperatorsOnMesh, JacobiansOfRestPositionsAreTangentProjectors) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  if (!test::load_property_mesh(GetParam(), V, F)) GTEST_SKIP() << "skipped: " << GetParam().name << " not found";
  const JacobianStack J = face_jacobians(V, F);
  const Eigen::MatrixXd N = face_normals(V, F);
  double worst = 0;
  for (Eigen::Index f = 0; f < F.rows(); ++f) {
    const Eigen::Vector3d n = N.row(f).transpose();
    const Eigen::Matrix3d P = Eigen::Matrix3d::Identity() - n * n.transpose();
    worst = std::max(worst, (J.block<3, 3>(3 * f, 0) - P).cwiseAbs().maxCoeff());
  }
  EXPECT_LE(worst, 1e-8);
}

std::string mesh_name(const ::testing::TestParamInfo<test::PropertyMesh>& info) {
  std::string s = info.param.name + (info.param.scale == 1 ? "" : info.param.scale > 1 ? "_x1e8" : "_x1em8");
  for (char& c : s)
    if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
  return s;
}

INSTANTIATE_TEST_SUITE_P(Meshes, OperatorsOnMesh, ::testing::ValuesIn(test::property_meshes()), mesh_name);

TEST(Operators, AnalyticRightTriangle) {
  Eigen::MatrixXd V(3, 3);
  V << 0, 0, 0, 2, 0, 0, 0, 1, 0;
  Eigen::MatrixXi F(1, 3);
  F << 0, 1, 2;
  EXPECT_DOUBLE_EQ(face_areas(V, F)[0], 1.0);
  const Eigen::MatrixXd G = gradient_operator(V, F);
  // Hat functions: φ1 = x/2, φ2 = y, φ0 = 1 − x/2 − y.
  Eigen::MatrixXd expected(3, 3);
  expected << -0.5, 0.5, 0, -1, 0, 1, 0, 0, 0;
  EXPECT_LE((G - expected).cwiseAbs().maxCoeff(), 1e-15);
  // Cotangent weights: right angle at 0 → edge (1,2) weight 0; angle at 1 has cot 2, at 2 cot 1/2.
  const Eigen::MatrixXd L = cotangent_laplacian(V, F);
  EXPECT_NEAR(L(1, 2), 0.0, 1e-15);
  EXPECT_NEAR(L(0, 2), -0.5 * 2.0, 1e-15);
  EXPECT_NEAR(L(0, 1), -0.5 * 0.5, 1e-15);
}

TEST(Operators, RejectsBadInput) {
  Eigen::MatrixXd V(3, 3);
  V << 0, 0, 0, 1, 0, 0, 2, 0, 0;  // collinear
  Eigen::MatrixXi F(1, 3);
  F << 0, 1, 2;
  EXPECT_THROW(gradient_operator(V, F), InvalidInput);
  F << 0, 1, 3;
  try {
    gradient_operator(V, F);
    FAIL() << "no throw";
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("F(0, 2) = 3 is out of range"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace dragd3d
