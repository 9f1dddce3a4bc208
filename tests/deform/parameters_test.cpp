// The 6-D rotation and the fused deformed-Jacobian op: analytic properties and finite differences.
#include "dragd3d/deform/parameters.h"

#include <gtest/gtest.h>

#include "dragd3d/core/error.h"
#include <torch/torch.h>

#include <Eigen/Dense>

#include "dragd3d/deform/rotation6d.h"
#include "support/gradcheck.h"

namespace dragd3d {
namespace {

const auto kF64 = torch::TensorOptions().dtype(torch::kFloat64);

TEST(Rotation6d, IdentityAndOrthonormal) {
  const Eigen::Matrix3d I = rotation_from_6d(kIdentityRotation6d);
  EXPECT_LT((I - Eigen::Matrix3d::Identity()).norm(), 1e-15);
  const double r6[6] = {0.3, -1.2, 0.7, 2.0, 0.1, -0.4};
  const Eigen::Matrix3d R = rotation_from_6d(r6);
  EXPECT_LT((R.transpose() * R - Eigen::Matrix3d::Identity()).norm(), 1e-14);
  EXPECT_NEAR(R.determinant(), 1.0, 1e-14);
  // First column is a/|a|; the third is orthogonal to a and b (DESIGN §1.2 construction).
  const Eigen::Vector3d a(0.3, -1.2, 0.7), b(2.0, 0.1, -0.4);
  EXPECT_LT((R.col(0) - a.normalized()).norm(), 1e-15);
  EXPECT_NEAR(R.col(2).dot(b), 0.0, 1e-14);
  // Scale invariance of the representation.
  const double r6s[6] = {0.6, -2.4, 1.4, 0.2, 0.01, -0.04};
  EXPECT_LT((rotation_from_6d(r6s) - R).norm(), 1e-14);
}

TEST(Rotation6d, BackwardMatchesFiniteDifferences) {
  const double r6[6] = {0.3, -1.2, 0.7, 2.0, 0.1, -0.4};
  Eigen::Matrix3d G;
  G << 0.1, -0.5, 0.3, 0.7, 0.2, -0.9, -0.4, 0.6, 0.8;
  double g6[6];
  rotation_from_6d_backward(r6, G, g6);
  for (int k = 0; k < 6; ++k) {
    double p[6], m[6];
    std::copy(r6, r6 + 6, p);
    std::copy(r6, r6 + 6, m);
    p[k] += 1e-6;
    m[k] -= 1e-6;
    const double fd = ((rotation_from_6d(p) - rotation_from_6d(m)).cwiseProduct(G)).sum() / 2e-6;
    EXPECT_NEAR(g6[k], fd, 1e-8) << "component " << k;
  }
}

// The cached reverse mode (the frame built once in the forward) equals the uncached one bit for bit.
TEST(Rotation6d, CachedMatchesUncached) {
  const double r6[6] = {0.3, -1.2, 0.7, 2.0, 0.1, -0.4};
  Eigen::Matrix3d G;
  G << 0.1, -0.5, 0.3, 0.7, 0.2, -0.9, -0.4, 0.6, 0.8;
  double cache[kRotation6dCacheSize];
  const Eigen::Matrix3d R = rotation_from_6d(r6, cache);
  EXPECT_EQ(R, rotation_from_6d(r6));
  double g_cached[6], g_plain[6];
  rotation_from_6d_backward_cached(r6, cache, G, g_cached);
  rotation_from_6d_backward(r6, G, g_plain);
  for (int k = 0; k < 6; ++k) EXPECT_EQ(g_cached[k], g_plain[k]) << "component " << k;
}

// The fused kernel's gradients equal the per-face chain rule through the public uncached
// functions bit for bit (what the kernel computed before it cached the frame and S·J).
TEST(DeformedJacobians, BackwardMatchesUncachedChainRule) {
  torch::manual_seed(8);
  const int m = 300;  // > the kernel's grain: several parallel chunks
  const at::Tensor J = torch::randn({m, 3, 3}, kF64);
  const at::Tensor G = torch::randn({m, 3, 3}, kF64);
  const at::Tensor r = torch::randn({m, 6}, kF64).set_requires_grad(true);
  const at::Tensor s = torch::randn({m, 6}, kF64).set_requires_grad(true);
  deformed_jacobians(r, s, J).backward(G);
  using RowMat3 = Eigen::Matrix<double, 3, 3, Eigen::RowMajor>;
  const double* pr = r.data_ptr<double>();
  const double* ps = s.data_ptr<double>();
  for (int i = 0; i < m; ++i) {
    const Eigen::Matrix3d Ri = rotation_from_6d(pr + 6 * i), Si = stretch_from_6d(ps + 6 * i);
    const Eigen::Map<const RowMat3> Ji(J.data_ptr<double>() + 9 * i), Gi(G.data_ptr<double>() + 9 * i);
    const Eigen::Matrix3d P = Si * Ji;
    const Eigen::Matrix3d GR = Gi * P.transpose();
    const Eigen::Matrix3d GP = Ri.transpose() * Gi;
    const Eigen::Matrix3d GS = GP * Ji.transpose();
    double gr[6], gs[6];
    rotation_from_6d_backward(pr + 6 * i, GR, gr);
    stretch_from_6d_backward(GS, gs);
    for (int k = 0; k < 6; ++k) {
      ASSERT_EQ(r.grad()[i][k].item<double>(), gr[k]) << "face " << i << " rotation " << k;
      ASSERT_EQ(s.grad()[i][k].item<double>(), gs[k]) << "face " << i << " stretch " << k;
    }
  }
}

TEST(DeformedJacobians, IdentityParametersGiveRestJacobians) {
  torch::manual_seed(1);
  const at::Tensor J = torch::randn({7, 3, 3}, kF64);
  const DeformParameters p = identity_parameters(7, Parameterisation::RotationStretch, false);
  EXPECT_TRUE(torch::allclose(deformed_jacobians(p, J), J, 0, 1e-15));
  const DeformParameters q = identity_parameters(7, Parameterisation::Free, true);
  EXPECT_TRUE(torch::allclose(deformed_jacobians(q, J), J, 0, 1e-15));
  EXPECT_EQ(q.translation.numel(), 3);
}

TEST(DeformedJacobians, MatchesUnfusedProduct) {
  torch::manual_seed(2);
  const int m = 5;
  const at::Tensor J = torch::randn({m, 3, 3}, kF64);
  const at::Tensor r = torch::randn({m, 6}, kF64), s = torch::randn({m, 6}, kF64);
  const at::Tensor M = deformed_jacobians(r, s, J);
  const at::Tensor R = rotation_matrices(r), S = stretch_matrices(s);
  EXPECT_TRUE(torch::allclose(M, torch::matmul(R, torch::matmul(S, J)), 1e-12, 1e-12));
  EXPECT_TRUE(torch::allclose(S, S.transpose(1, 2)));
}

TEST(DeformedJacobians, GradcheckRotationAndStretch) {
  torch::manual_seed(3);
  const int m = 6;
  const at::Tensor J = torch::randn({m, 3, 3}, kF64);
  const at::Tensor W = torch::randn({m, 3, 3}, kF64);
  const at::Tensor r0 = torch::randn({m, 6}, kF64), s0 = torch::randn({m, 6}, kF64);
  const auto rr = test::gradcheck([&](const torch::Tensor& r) { return (deformed_jacobians(r, s0, J) * W).sum(); }, r0);
  EXPECT_LT(rr.rel_error, 1e-6) << rr.report;
  const auto rs = test::gradcheck([&](const torch::Tensor& s) { return (deformed_jacobians(r0, s, J) * W).sum(); }, s0);
  EXPECT_LT(rs.rel_error, 1e-6) << rs.report;
  const at::Tensor T0 = torch::randn({m, 9}, kF64);
  const auto rt = test::gradcheck([&](const torch::Tensor& T) { return (deformed_jacobians_free(T, J) * W).sum(); }, T0);
  EXPECT_LT(rt.rel_error, 1e-6) << rt.report;
}

TEST(DeformedJacobians, RejectsBadShapes) {
  const at::Tensor J = torch::zeros({4, 3, 3}, kF64);
  EXPECT_THROW(deformed_jacobians(torch::zeros({4, 5}, kF64), torch::zeros({4, 6}, kF64), J), InvalidInput);
  EXPECT_THROW(deformed_jacobians(torch::zeros({4, 6}), torch::zeros({4, 6}, kF64), J), InvalidInput);
  EXPECT_THROW(deformed_jacobians_free(torch::zeros({3, 9}, kF64), J), InvalidInput);
}

}  // namespace
}  // namespace dragd3d
