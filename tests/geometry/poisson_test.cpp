// The Poisson solve on real meshes: the mesh's own Jacobians give back V (soft and hard), a
// global rotation Q gives Q·V and a uniform scale s gives s·V up to translation, at scales 1,
// 1e8 and 1e-8; CHOLMOD agrees with Eigen's LDLᵀ; the two-range face loops are the adjoint of
// each other and do not depend on the thread count; failures explain themselves.
#include "dragd3d/geometry/poisson.h"

#include <ATen/Parallel.h>
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <Eigen/SparseCholesky>

#include "dragd3d/core/error.h"
#include "dragd3d/geometry/submesh.h"
#include "dragd3d/mesh/mesh.h"
#include "geometry_fixtures.h"

namespace dragd3d {
namespace {

Eigen::MatrixXd centred(const Eigen::MatrixXd& X) { return X.rowwise() - X.colwise().mean(); }

JacobianStack transform_all(const JacobianStack& J, const Eigen::Matrix3d& T) {
  JacobianStack out(J.rows(), 3);
  for (Eigen::Index f = 0; f < J.rows() / 3; ++f) out.block<3, 3>(3 * f, 0) = T * J.block<3, 3>(3 * f, 0);
  return out;
}

// A region of about a third of the mesh (faces whose centroid is below a height), so that the
// hard mode has a boundary.
std::vector<int> lower_third(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F) {
  const double lo = V.col(1).minCoeff(), hi = V.col(1).maxCoeff();
  std::vector<int> faces;
  for (Eigen::Index f = 0; f < F.rows(); ++f) {
    const double y = (V(F(f, 0), 1) + V(F(f, 1), 1) + V(F(f, 2), 1)) / 3;
    if (y < lo + (hi - lo) / 3) faces.push_back(static_cast<int>(f));
  }
  return faces;
}

class PoissonOnMesh : public ::testing::TestWithParam<test::PropertyMesh> {};

TEST_P(PoissonOnMesh, RoundTripRotationAndScale) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  if (!test::load_property_mesh(GetParam(), V, F)) GTEST_SKIP() << "skipped: " << GetParam().name << " not found";
  const double diag = bounding_box_diagonal(V);

  const PoissonSolver soft(V, F, {BoundaryMode::Soft, {}});
  const JacobianStack& J = soft.rest_jacobians();
  EXPECT_LE((soft.solve(J) - V).cwiseAbs().maxCoeff(), 1e-8 * diag) << "soft round trip";

  const Eigen::Matrix3d Q = Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, -0.5).normalized()).toRotationMatrix();
  const Eigen::MatrixXd VQ = soft.solve(transform_all(J, Q));
  EXPECT_LE((centred(VQ) - centred(V * Q.transpose())).cwiseAbs().maxCoeff(), 1e-8 * diag) << "rotation";

  const double s = 1.7;
  const Eigen::MatrixXd Vs = soft.solve(J * s);
  EXPECT_LE((centred(Vs) - centred(V * s)).cwiseAbs().maxCoeff(), 1e-8 * diag * s) << "scale";

  // Hard: a sub-region with its boundary as Dirichlet vertices.
  const std::vector<int> region = lower_third(V, F);
  const SubMesh roi = extract_submesh(V, F, region, {region.front()});
  ASSERT_FALSE(roi.boundary_vertices.empty());
  const PoissonSolver hard(roi.V, roi.F, {BoundaryMode::Hard, roi.boundary_vertices});
  EXPECT_LE((hard.solve(hard.rest_jacobians()) - roi.V).cwiseAbs().maxCoeff(), 1e-8 * diag) << "hard round trip";
  // Soft on the same region, re-centred on its boundary's bounding box.
  const PoissonSolver soft_roi(roi.V, roi.F, {BoundaryMode::Soft, roi.boundary_vertices});
  EXPECT_LE((soft_roi.solve(soft_roi.rest_jacobians()) - roi.V).cwiseAbs().maxCoeff(), 1e-8 * diag)
      << "soft round trip on a region";
}

std::string mesh_name(const ::testing::TestParamInfo<test::PropertyMesh>& info) {
  std::string s = info.param.name + (info.param.scale == 1 ? "" : info.param.scale > 1 ? "_x1e8" : "_x1em8");
  for (char& c : s)
    if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
  return s;
}

INSTANTIATE_TEST_SUITE_P(Meshes, PoissonOnMesh, ::testing::ValuesIn(test::property_meshes()), mesh_name);

TEST(Poisson, CholmodAgreesWithEigenLDLT) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  test::sphere_mesh(3, V, F);
  const PoissonSolver solver(V, F, {BoundaryMode::Soft, {}});
  // solve_raw pins vertex 0: compare with Eigen on L without row/column 0.
  const Eigen::Index n = V.rows();
  Eigen::MatrixXd b = Eigen::MatrixXd::Random(n, 3);
  b.row(0).setZero();
  const Eigen::MatrixXd x = solver.solve_raw(b);
  const SparseMatrixd Lr = solver.laplacian().bottomRightCorner(n - 1, n - 1);
  Eigen::SimplicialLDLT<SparseMatrixd> ldlt(Lr);
  ASSERT_EQ(ldlt.info(), Eigen::Success);
  const Eigen::MatrixXd xe = ldlt.solve(b.bottomRows(n - 1));
  EXPECT_LE((x.bottomRows(n - 1) - xe).cwiseAbs().maxCoeff() / xe.cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_EQ(x.row(0).norm(), 0.0);
}

TEST(Poisson, HardBoundaryVerticesStayExactly) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  test::grid_mesh(12, 9, V, F);
  std::vector<int> boundary;
  for (int v = 0; v < V.rows(); ++v)
    if (V(v, 0) == 0 || V(v, 0) == 1 || V(v, 1) == 0 || V(v, 1) == 1) boundary.push_back(v);
  const PoissonSolver hard(V, F, {BoundaryMode::Hard, boundary});
  const Eigen::Matrix3d Q = Eigen::AngleAxisd(0.4, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  const Eigen::MatrixXd X = hard.solve(transform_all(hard.rest_jacobians(), Q));
  for (int v : boundary) EXPECT_EQ((X.row(v) - V.row(v)).norm(), 0.0) << "vertex " << v;
}

TEST(Poisson, SoftKeepsTheAnchorBoundingBoxCentre) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  test::grid_mesh(10, 10, V, F);
  const std::vector<int> anchors = {0, 5, 10, 60};
  const PoissonSolver soft(V, F, {BoundaryMode::Soft, anchors});
  const Eigen::MatrixXd X = soft.solve(soft.rest_jacobians() * 2.0);
  Eigen::RowVector3d lo = X.row(anchors[0]), hi = lo, lo0 = V.row(anchors[0]), hi0 = lo0;
  for (int a : anchors) {
    lo = lo.cwiseMin(X.row(a)), hi = hi.cwiseMax(X.row(a));
    lo0 = lo0.cwiseMin(V.row(a)), hi0 = hi0.cwiseMax(V.row(a));
  }
  EXPECT_LE(((lo + hi) - (lo0 + hi0)).norm(), 1e-12);
}

// A sphere of test::sphere_mesh(subdivisions), its bottom cap (Dirichlet vertices for the hard
// mode, anchors for the soft one), and the three boundary modes over it.
struct CappedSphere {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  std::vector<int> cap;
  explicit CappedSphere(int subdivisions) {
    test::sphere_mesh(subdivisions, V, F);
    for (int v = 0; v < V.rows(); ++v)
      if (V(v, 2) < -0.8 * V.col(2).cwiseAbs().maxCoeff()) cap.push_back(v);
  }
  std::vector<PoissonOptions> every_boundary_mode() const {
    return {PoissonOptions{BoundaryMode::Soft, {}}, PoissonOptions{BoundaryMode::Soft, cap},
            PoissonOptions{BoundaryMode::Hard, cap}};
  }
};

// From 2048 faces on the face loops run as two face ranges (two threads when available). The
// solve is affine in M within one arg-max pattern of the re-centring and positively homogeneous
// about S(0), so the adjoint must satisfy ⟨dℓ/dM, M⟩ = ⟨dV, S(M) − S(0)⟩; and one or two
// threads must give bit-identical results.
TEST(Poisson, SplitFaceLoopsAreAdjointAndThreadIndependent) {
  const CappedSphere sphere(6);
  const Eigen::MatrixXd& V = sphere.V;
  const Eigen::MatrixXi& F = sphere.F;
  ASSERT_GE(F.rows(), 32768);  // kSplitFaces in poisson.cpp: the face loops run as two ranges
  ASSERT_FALSE(sphere.cap.empty());
  const int threads_before = at::get_num_threads();
  for (const PoissonOptions& options : sphere.every_boundary_mode()) {
    const PoissonSolver solver(V, F, options);
    const JacobianStack M = solver.rest_jacobians() + 0.3 * JacobianStack::Random(3 * F.rows(), 3);
    const Eigen::MatrixXd dV = Eigen::MatrixXd::Random(V.rows(), 3);
    Eigen::MatrixXd X[2];
    JacobianStack dM[2];
    for (int t : {1, 2}) {
      at::set_num_threads(t);
      X[t - 1] = solver.solve(M);
      dM[t - 1] = solver.solve_adjoint(dV, X[t - 1]);
    }
    at::set_num_threads(threads_before);
    EXPECT_TRUE(X[0] == X[1]);
    EXPECT_TRUE(dM[0] == dM[1]);
    const Eigen::MatrixXd X0 = solver.solve(JacobianStack::Zero(3 * F.rows(), 3));
    const double lhs = (dM[0].array() * M.array()).sum();
    const double rhs = (dV.array() * (X[0] - X0).array()).sum();
    EXPECT_LE(std::abs(lhs - rhs), 1e-10 * std::abs(rhs)) << "boundary " << static_cast<int>(options.boundary)
                                                          << ", " << options.anchor_vertices.size() << " anchors";
  }
}

// The split solve (columns 0–1 and column 2 at the same time on two threads) gives the very bits of
// the three-column solve: against one thread, and against a solver built without it, forward and
// adjoint, every boundary mode.
TEST(Poisson, SplitSolveIsBitEqualToTheThreeColumnSolve) {
  const CappedSphere sphere(5);
  const Eigen::MatrixXd& V = sphere.V;
  const Eigen::MatrixXi& F = sphere.F;
  const int threads_before = at::get_num_threads();
  for (const PoissonOptions& options : sphere.every_boundary_mode()) {
    const int before = detail::set_split_solve_min_vertices(1000000000);
    const PoissonSolver whole(V, F, options);
    detail::set_split_solve_min_vertices(100);
    const PoissonSolver split(V, F, options);
    detail::set_split_solve_min_vertices(before);
    const JacobianStack M = whole.rest_jacobians() + 0.3 * JacobianStack::Random(3 * F.rows(), 3);
    const Eigen::MatrixXd dV = Eigen::MatrixXd::Random(V.rows(), 3);
    at::set_num_threads(2);
    const Eigen::MatrixXd X = whole.solve(M), Xs = split.solve(M);
    const JacobianStack dM = whole.solve_adjoint(dV, X), dMs = split.solve_adjoint(dV, X);
    at::set_num_threads(1);
    const Eigen::MatrixXd X1 = split.solve(M);
    const JacobianStack dM1 = split.solve_adjoint(dV, X);
    at::set_num_threads(threads_before);
    EXPECT_GT(X.cwiseAbs().maxCoeff(), 0.0);
    EXPECT_TRUE(Xs == X) << "max difference " << (Xs - X).cwiseAbs().maxCoeff();
    EXPECT_TRUE(dMs == dM) << "max difference " << (dMs - dM).cwiseAbs().maxCoeff();
    EXPECT_TRUE(X1 == X);
    EXPECT_TRUE(dM1 == dM);
  }
}

// Large systems are ordered by METIS's nested dissection: a sparser factor of the same system, so
// forward and adjoint solves agree with the AMD-ordered solver to rounding, in every boundary mode.
TEST(Poisson, NestedDissectionSolvesTheSameSystemWithASparserFactor) {
  const CappedSphere sphere(5);
  const Eigen::MatrixXd& V = sphere.V;
  const Eigen::MatrixXi& F = sphere.F;
  for (const PoissonOptions& options : sphere.every_boundary_mode()) {
    const int before = detail::set_nested_dissection_min_vertices(1000000000);
    const PoissonSolver amd(V, F, options);
    detail::set_nested_dissection_min_vertices(100);
    const PoissonSolver nd(V, F, options);
    detail::set_nested_dissection_min_vertices(before);
    EXPECT_FALSE(amd.nested_dissection());
    ASSERT_TRUE(nd.nested_dissection()) << "CHOLMOD without METIS: the AMD fallback was taken";
    EXPECT_LT(nd.factor_nonzeros(), 0.95 * amd.factor_nonzeros());
    const JacobianStack M = amd.rest_jacobians() + 0.3 * JacobianStack::Random(3 * F.rows(), 3);
    const Eigen::MatrixXd dV = Eigen::MatrixXd::Random(V.rows(), 3);
    const Eigen::MatrixXd X = amd.solve(M), Xn = nd.solve(M);
    const JacobianStack dM = amd.solve_adjoint(dV, X), dMn = nd.solve_adjoint(dV, X);
    EXPECT_GT(X.cwiseAbs().maxCoeff(), 0.1);
    EXPECT_LT((Xn - X).cwiseAbs().maxCoeff(), 1e-10 * X.cwiseAbs().maxCoeff());
    EXPECT_LT((dMn - dM).cwiseAbs().maxCoeff(), 1e-10 * dM.cwiseAbs().maxCoeff());
  }
}

// The AVX2 + FMA face loops (picked at run time) and the portable ones agree to rounding, on a
// mesh large enough for the split face ranges and with every boundary mode.
TEST(Poisson, PortableAndAvx2FaceLoopsAgree) {
  const CappedSphere sphere(6);
  const Eigen::MatrixXd& V = sphere.V;
  const Eigen::MatrixXi& F = sphere.F;
  for (const PoissonOptions& options : sphere.every_boundary_mode()) {
    detail::set_poisson_avx2_allowed(false);
    const PoissonSolver portable(V, F, options);
    detail::set_poisson_avx2_allowed(true);
    const PoissonSolver fast(V, F, options);
    const JacobianStack M = portable.rest_jacobians() + 0.3 * JacobianStack::Random(3 * F.rows(), 3);
    const Eigen::MatrixXd dV = Eigen::MatrixXd::Random(V.rows(), 3);
    const Eigen::MatrixXd X0 = portable.solve(M), X1 = fast.solve(M);
    const JacobianStack dM0 = portable.solve_adjoint(dV, X0), dM1 = fast.solve_adjoint(dV, X0);
    EXPECT_LE((X0 - X1).cwiseAbs().maxCoeff(), 1e-10 * X0.cwiseAbs().maxCoeff());
    EXPECT_LE((dM0 - dM1).cwiseAbs().maxCoeff(), 1e-10 * dM0.cwiseAbs().maxCoeff());
    EXPECT_GT(dM0.cwiseAbs().maxCoeff(), 0.0);
#if defined(__x86_64__)
    // FMA rounds differently: bit-identical results would mean both ran the same loops.
    if (__builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma")) {
      EXPECT_FALSE(X0 == X1 && dM0 == dM1);
    }
#endif
  }
}

// Two components, each with its own translation (issue 35): the rest Jacobians solve back to
// the rest positions exactly as one component does; a Jacobian stack that translates nothing but
// scales component 1 by 2 keeps component 0 and re-centres component 1 on its own anchors'
// bounding box; pins hold their vertex exactly and fix their component instead; the adjoint
// matches finite differences of a linear functional.
TEST(Poisson, EachComponentGetsItsOwnTranslation) {
  Eigen::MatrixXd V(8, 3);
  V << 0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 1, 0.2,  //
      5, 0, 0, 6, 0, 0, 5, 1, 0, 6, 1, -0.3;
  Eigen::MatrixXi F(4, 3);
  F << 0, 1, 2, 1, 3, 2, 4, 5, 6, 5, 7, 6;
  for (const auto& options : {PoissonOptions(BoundaryMode::Soft), PoissonOptions(BoundaryMode::Soft, {0, 1, 4, 6}),
                              PoissonOptions(BoundaryMode::Soft, {}, {7}), PoissonOptions(BoundaryMode::Hard, {0, 4})}) {
    const PoissonSolver solver(V, F, options);
    EXPECT_LE((solver.solve(solver.rest_jacobians()) - V).cwiseAbs().maxCoeff(), 1e-12);
    // Component 1's Jacobians doubled: its shape doubles about a point its fixing decides.
    JacobianStack M = solver.rest_jacobians();
    M.bottomRows(6) *= 2;
    const Eigen::MatrixXd X = solver.solve(M);
    EXPECT_LE((X.topRows(4) - V.topRows(4)).cwiseAbs().maxCoeff(), 1e-12);
    const Eigen::MatrixXd shape = X.bottomRows(4).rowwise() - X.row(4);
    const Eigen::MatrixXd rest = V.bottomRows(4).rowwise() - V.row(4);
    EXPECT_LE((shape - 2 * rest).cwiseAbs().maxCoeff(), 1e-12);
    if (!options.pinned_vertices.empty()) {
      EXPECT_EQ(X.row(7), V.row(7));  // a pin is held bit for bit
    } else if (options.boundary == BoundaryMode::Soft) {
      std::vector<int> anchors = options.anchor_vertices.empty() ? std::vector<int>{4, 5, 6, 7} : std::vector<int>{4, 6};
      Eigen::RowVector3d lo = X.row(anchors[0]), hi = lo, lo0 = V.row(anchors[0]), hi0 = lo0;
      for (int a : anchors) {
        lo = lo.cwiseMin(X.row(a)), hi = hi.cwiseMax(X.row(a));
        lo0 = lo0.cwiseMin(V.row(a)), hi0 = hi0.cwiseMax(V.row(a));
      }
      EXPECT_LE((0.5 * (lo + hi) - 0.5 * (lo0 + hi0)).cwiseAbs().maxCoeff(), 1e-12);
    } else {
      EXPECT_EQ(X.row(4), V.row(4));
    }
    // Adjoint: d⟨W, solve(M)⟩/dM against central differences (away from anchor ties).
    Eigen::MatrixXd W = Eigen::MatrixXd::Random(8, 3);
    JacobianStack M0 = solver.rest_jacobians() + 0.1 * JacobianStack::Random(12, 3);
    const JacobianStack dM = solver.solve_adjoint(W, solver.solve(M0));
    double worst = 0;
    for (Eigen::Index r = 0; r < M0.rows(); ++r)
      for (int c = 0; c < 3; ++c) {
        JacobianStack Mp = M0, Mm = M0;
        Mp(r, c) += 1e-6;
        Mm(r, c) -= 1e-6;
        const double fd = ((solver.solve(Mp) - solver.solve(Mm)).cwiseProduct(W)).sum() / 2e-6;
        worst = std::max(worst, std::abs(fd - dM(r, c)));
      }
    EXPECT_LE(worst, 1e-6);
  }
}

TEST(Poisson, HardNeedsABoundaryVertexInEveryComponent) {
  Eigen::MatrixXd V(6, 3);
  V << 0, 0, 0, 1, 0, 0, 0, 1, 0, 5, 0, 0, 6, 0, 0, 5, 1, 0;
  Eigen::MatrixXi F(2, 3);
  F << 0, 1, 2, 3, 4, 5;
  EXPECT_NO_THROW(PoissonSolver(V, F, {BoundaryMode::Hard, {0, 3}}));
  try {
    PoissonSolver solver(V, F, {BoundaryMode::Hard, {0}});
    FAIL() << "no throw";
  } catch (const SolverError& e) {
    EXPECT_NE(std::string(e.what()).find("1 of the region's 2 connected components touch no boundary vertex"),
              std::string::npos) << e.what();
  }
}

TEST(Poisson, HardWithoutBoundaryIsAnError) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  test::sphere_mesh(1, V, F);
  EXPECT_THROW(PoissonSolver(V, F, {BoundaryMode::Hard, {}}), InvalidInput);
}

}  // namespace
}  // namespace dragd3d
