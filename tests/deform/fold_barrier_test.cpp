// The fold guard's orientation barrier (eq. fold_barrier): the scalar barrier against its closed
// form and finite differences, c_i on analytic deformations (rotation, reflection, scale), and
// the loss's gradient w.r.t. the solved vertices by finite differences, inside the log part and
// in the continuation past a fold.
#include "dragd3d/deform/fold_barrier.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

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

// The 6-D vector (first two columns) of rotation R.
at::Tensor rotation6d_of(const Eigen::Matrix3d& R, int64_t m) {
  at::Tensor r = torch::empty({m, 6}, kF64);
  for (int64_t i = 0; i < m; ++i)
    for (int k = 0; k < 3; ++k) {
      r[i][k] = R(k, 0);
      r[i][3 + k] = R(k, 1);
    }
  return r;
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
  EXPECT_THROW(FoldBarrier(Eigen::MatrixXd::Zero(3, 3), Eigen::MatrixXi::Zero(1, 3), 0.1), InvalidInput);
}

TEST(FoldBarrier, OrientationIsTheAreaRatioAlongTheRotatedRestNormal) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  test::grid_mesh(4, 4, V, F);
  const FoldBarrier barrier(V, F, 0.25);
  const int64_t m = F.rows();
  // A rotation by 120° about an in-plane axis, with the faces' own rotations saying so: c = 1.
  const Eigen::Matrix3d R = Eigen::AngleAxisd(2.1, Eigen::Vector3d(1, 2, 0).normalized()).toRotationMatrix();
  const Eigen::MatrixXd VR = (V * R.transpose()).eval();
  at::Tensor c = barrier.orientation(to_tensor(VR), rotation6d_of(R, m));
  EXPECT_NEAR(c.min().item<double>(), 1.0, 1e-12);
  EXPECT_NEAR(c.max().item<double>(), 1.0, 1e-12);
  // The same vertices against the rest normals: the faces point away from them (cos 120° = −½).
  c = barrier.orientation(to_tensor(VR), at::Tensor());
  EXPECT_NEAR(c.max().item<double>(), std::cos(2.1), 1e-12);
  // A reflection through the plane (z → −z does nothing to a flat grid; x → −x flips it): −1.
  Eigen::MatrixXd VF = V;
  VF.col(0) *= -1;
  c = barrier.orientation(to_tensor(VF), at::Tensor());
  EXPECT_NEAR(c.max().item<double>(), -1.0, 1e-12);
  FoldStats st;
  barrier.loss(to_tensor(VF), at::Tensor(), &st);
  EXPECT_EQ(st.folded_faces, m);
  EXPECT_EQ(st.active_faces, m);
  // A uniform scale by s: the area ratio s².
  c = barrier.orientation(to_tensor(0.3 * V), at::Tensor());
  EXPECT_NEAR(c.min().item<double>(), 0.09, 1e-12);
  // At rest the loss is an exact 0 with no graph (the guard is inert).
  const at::Tensor rest = to_tensor(V).requires_grad_(true);
  const at::Tensor l = barrier.loss(rest, at::Tensor(), &st);
  EXPECT_EQ(l.item<double>(), 0.0);
  EXPECT_FALSE(l.requires_grad());
  EXPECT_EQ(st.active_faces, 0);
  EXPECT_DOUBLE_EQ(st.min_c, 1.0);
}

TEST(FoldBarrier, GradientMatchesFiniteDifferencesInsideAndPastTheBarrier) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  test::grid_mesh(6, 6, V, F);
  const FoldBarrier barrier(V, F, 0.5);
  // Squash the grid in x towards a line and jitter it: faces from inside the log part (0 < c < ε)
  // to folded (c < 0, the continuation), and some outside the barrier.
  torch::manual_seed(3);
  at::Tensor V0 = to_tensor(V);
  V0.select(1, 0).mul_(0.35);
  V0 = V0 + 0.04 * torch::randn_like(V0);
  const at::Tensor r6 = rotation6d_of(Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitZ()).toRotationMatrix(), F.rows());
  FoldStats st;
  barrier.loss(V0, r6, &st);
  const at::Tensor c = barrier.orientation(V0, r6);
  const int in_log = (c > 0.5e-3).logical_and(c < 0.5).sum().item<int>();
  ASSERT_GT(in_log, 3) << "the case must reach into the barrier";
  ASSERT_GT(st.folded_faces, 0) << "the case must fold a face";
  ASSERT_LT(st.active_faces, F.rows()) << "the case must keep some faces outside the barrier";
  test::GradcheckOptions o;
  o.eps = 1e-7;
  o.rtol = 1e-5;
  const auto res = test::gradcheck([&](const at::Tensor& x) { return barrier.loss(x, r6); }, V0, o);
  EXPECT_LT(res.rel_error, 1e-5) << res.report;
  EXPECT_GT(res.max_abs_numeric, 0);
}

}  // namespace
}  // namespace dragd3d
