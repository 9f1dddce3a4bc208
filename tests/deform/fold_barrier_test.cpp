// The fold guard's orientation barrier (eq. fold_barrier): the scalar barrier against its closed
// form and finite differences, c_i on analytic deformations (rotation, reflection, scale), and
// the loss's gradient w.r.t. the solved vertices by finite differences, inside the log part and
// in the continuation past a fold.
#include "dragd3d/deform/fold_barrier.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <Eigen/Geometry>
#include <cmath>

#include "dragd3d/core/error.h"
#include "support/gradcheck.h"
#include "support/mesh_gen.h"

namespace dragd3d {
namespace {

const auto kF64 = torch::TensorOptions().dtype(torch::kFloat64);

at::Tensor to_tensor(const Eigen::MatrixXd& M) {
  at::Tensor t = torch::empty({M.rows(), 3}, kF64);
  for (Eigen::Index i = 0; i < M.rows(); ++i)
    for (int k = 0; k < 3; ++k) t[i][k] = M(i, k);
  return t;
}

FoldBarrier barrier_of(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F, double eps = 0.25, double crease = 0.25) {
  return FoldBarrier(V, F, Eigen::MatrixXi(0, 3), Eigen::MatrixXd(0, 3), eps, crease);
}

TEST(FoldBarrier, ScalarBarrierMatchesItsClosedFormAndDerivative) {
  const double e = 0.25;
  EXPECT_EQ(fold_barrier_value(e, e), 0.0);
  EXPECT_EQ(fold_barrier_value(1.0, e), 0.0);
  EXPECT_EQ(fold_barrier_derivative(0.5, e), 0.0);
  EXPECT_NEAR(fold_barrier_derivative(e * (1 - 1e-9), e), 0.0, 1e-12);  // C¹ at ε
  const double c = 0.1;
  EXPECT_NEAR(fold_barrier_value(c, e), -std::pow((c - e) / e, 2) * std::log(c / e), 1e-15);
  // Positive and decreasing below ε, finite (continued) at and past 0.
  double previous = 0;
  for (double x = e - 1e-3; x > -0.5; x -= 0.0137) {
    const double v = fold_barrier_value(x, e);
    EXPECT_GT(v, previous) << "c = " << x;
    EXPECT_TRUE(std::isfinite(v));
    previous = v;
    const double h = 1e-7;
    const double fd = (fold_barrier_value(x + h, e) - fold_barrier_value(x - h, e)) / (2 * h);
    EXPECT_NEAR(fold_barrier_derivative(x, e), fd, 1e-5 * std::max(1.0, std::abs(fd))) << "c = " << x;
  }
  // Continuous where the log part hands over to its Taylor polynomial (c_lo = ε/1000).
  const double lo = e * 1e-3;
  EXPECT_NEAR(fold_barrier_value(lo * (1 + 1e-12), e), fold_barrier_value(lo * (1 - 1e-12), e), 1e-9);
  EXPECT_THROW(barrier_of(Eigen::MatrixXd::Zero(3, 3), Eigen::MatrixXi::Zero(1, 3)), InvalidInput);
  Eigen::MatrixXd V(3, 3);
  V << 0, 0, 0, 1, 0, 0, 0, 1, 0;
  Eigen::MatrixXi F(1, 3);
  F << 0, 1, 2;
  EXPECT_THROW(barrier_of(V, F, 1.5), InvalidInput);
  EXPECT_THROW(FoldBarrier(V, F, Eigen::MatrixXi::Constant(1, 3, 7), Eigen::MatrixXd(0, 3), 0.2, 0.2), InvalidInput);
}

TEST(FoldBarrier, OrientationIsTheAreaRatioAlongTheRestNormal) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  test::grid_mesh(4, 4, V, F);
  const FoldBarrier barrier = barrier_of(V, F);
  const int64_t m = F.rows();
  // A rotation by 2.1 rad about an in-plane axis: every face keeps its area and turns 120° from
  // its rest normal, c = cos 2.1 < 0: flipped, as `dragd3d metrics` counts it.
  const Eigen::Matrix3d R = Eigen::AngleAxisd(2.1, Eigen::Vector3d(1, 2, 0).normalized()).toRotationMatrix();
  at::Tensor c = barrier.orientation(to_tensor((V * R.transpose()).eval()));
  EXPECT_NEAR(c.min().item<double>(), std::cos(2.1), 1e-12);
  EXPECT_NEAR(c.max().item<double>(), std::cos(2.1), 1e-12);
  // A reflection (x → −x): −1 on every face, all of them folded and inside the barrier.
  Eigen::MatrixXd VF = V;
  VF.col(0) *= -1;
  c = barrier.orientation(to_tensor(VF));
  EXPECT_NEAR(c.max().item<double>(), -1.0, 1e-12);
  FoldStats st;
  barrier.loss(to_tensor(VF), &st);
  EXPECT_EQ(st.folded_faces, m);
  EXPECT_EQ(st.flipped_faces, m);
  EXPECT_EQ(st.active_faces, m);
  EXPECT_EQ(st.active_creases, 0);  // reflected as a whole, the grid is still flat
  // A uniform scale by s: the area ratio s².
  c = barrier.orientation(to_tensor(0.3 * V));
  EXPECT_NEAR(c.min().item<double>(), 0.09, 1e-12);
  // At rest the loss is an exact 0 with no graph (the guard is inert).
  const at::Tensor rest = to_tensor(V).requires_grad_(true);
  const at::Tensor l = barrier.loss(rest, &st);
  EXPECT_EQ(l.item<double>(), 0.0);
  EXPECT_FALSE(l.requires_grad());
  EXPECT_EQ(st.active_faces + st.active_creases, 0);
  EXPECT_DOUBLE_EQ(st.min_c, 1.0);
}

TEST(FoldBarrier, CreasesAndCollarFaces) {
  // Two triangles on the edge (0, 1): a flat rest pose, then folded about the edge.
  Eigen::MatrixXd V(4, 3);
  V << 0, 0, 0, 1, 0, 0, 0.5, 1, 0, 0.5, -1, 0;
  Eigen::MatrixXi F(2, 3);
  F << 0, 1, 2, 1, 0, 3;
  const FoldBarrier barrier = barrier_of(V, F, 0.25, 0.25);
  for (const double angle : {0.3, 2.0, 2.9}) {  // the second triangle turned about the x axis
    Eigen::MatrixXd W = V;
    W.row(3) << 0.5, -std::cos(angle), std::sin(angle);
    FoldStats st;
    const double value = barrier.loss(to_tensor(W), &st).item<double>();
    const double k = 0.5 * (1 + std::cos(angle));  // (1 + n0·n1)/2
    EXPECT_EQ(st.active_creases, k < 0.25 ? 1 : 0) << angle;
    EXPECT_NEAR(value, 0.5 * fold_barrier_value(k, 0.25) + 0.5 * fold_barrier_value(std::cos(angle), 0.25), 1e-12)
        << angle;
  }
  // A collar face: corners 0 and 1 of the region and a fixed point (index 3 = row 0 of `fixed`).
  Eigen::MatrixXi C(1, 3);
  C << 1, 0, 3;
  Eigen::MatrixXd P(1, 3);
  P << 0.5, -1, 0;
  Eigen::MatrixXi F1 = F.topRows(1);
  const FoldBarrier with_collar(V.topRows(3), F1, C, P, 0.25, 0.25);
  EXPECT_EQ(with_collar.num_faces(), 2);
  Eigen::MatrixXd W = V.topRows(3);
  W.row(1) << 0.5, -1.5, 0;  // region corner 1 dragged past the fixed point: the collar flips, face 0 does not
  const at::Tensor c = with_collar.orientation(to_tensor(W));
  EXPECT_GT(c[0].item<double>(), 0);
  EXPECT_LT(c[1].item<double>(), 0);
}

TEST(FoldBarrier, GradientMatchesFiniteDifferencesInsideAndPastTheBarrier) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  test::grid_mesh(6, 6, V, F);
  // The last row of vertices becomes fixed points of a collar: the faces that use them.
  const int n = static_cast<int>(V.rows()) - 7;
  std::vector<int> roi, collar;
  for (int f = 0; f < F.rows(); ++f) (F.row(f).maxCoeff() < n ? roi : collar).push_back(f);
  Eigen::MatrixXi FR(static_cast<Eigen::Index>(roi.size()), 3), FC(static_cast<Eigen::Index>(collar.size()), 3);
  for (size_t i = 0; i < roi.size(); ++i) FR.row(static_cast<Eigen::Index>(i)) = F.row(roi[i]);
  for (size_t i = 0; i < collar.size(); ++i) FC.row(static_cast<Eigen::Index>(i)) = F.row(collar[i]);
  ASSERT_GT(FC.rows(), 0);
  const FoldBarrier barrier(V.topRows(n), FR, FC, V.bottomRows(7), 0.5, 0.5);
  // Squash the grid in x towards a line, lift it in z and jitter it: faces from inside the log
  // part to folded (the continuation), creases closing, and some of each outside the barrier.
  torch::manual_seed(3);
  at::Tensor V0 = to_tensor(V.topRows(n));
  V0.select(1, 0).mul_(0.35);
  V0 = V0 + 0.05 * torch::randn_like(V0);
  FoldStats st;
  barrier.loss(V0, &st);
  const at::Tensor c = barrier.orientation(V0);
  const int in_log = (c > 0.5e-3).logical_and(c < 0.5).sum().item<int>();
  ASSERT_GT(in_log, 3) << "the case must reach into the barrier";
  ASSERT_GT(st.folded_faces, 0) << "the case must fold a face";
  ASSERT_GT(st.active_creases, 0) << "the case must close a crease";
  ASSERT_LT(st.active_faces, barrier.num_faces()) << "the case must keep some faces outside the barrier";
  test::GradcheckOptions o;
  o.eps = 1e-7;
  o.rtol = 1e-5;
  const auto res = test::gradcheck([&](const at::Tensor& x) { return barrier.loss(x); }, V0, o);
  EXPECT_LT(res.rel_error, 1e-5) << res.report;
  EXPECT_GT(res.max_abs_numeric, 0);
}

}  // namespace
}  // namespace dragd3d
