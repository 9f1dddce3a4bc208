// The fused regulariser / boundary building block, handle tracking and the face graph.
#include "dragd3d/deform/losses.h"

#include <gtest/gtest.h>

#include "dragd3d/core/error.h"
#include <torch/torch.h>

#include "support/gradcheck.h"
#include "support/mesh_gen.h"

namespace dragd3d {
namespace {

const auto kF64 = torch::TensorOptions().dtype(torch::kFloat64);

TEST(FaceGraph, GridAdjacency) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  test::grid_mesh(3, 2, V, F);  // 12 triangles
  const FaceGraph g = face_graph(F);
  // Interior edges of a 3×2 grid of split quads: 3·2 diagonals + 2·2 vertical + 3·1 horizontal.
  EXPECT_EQ(g.num_pairs(), 6 + 4 + 3);
  EXPECT_EQ(g.offsets[F.rows()].item<int64_t>(), 2 * g.num_pairs());
  for (int64_t f = 0; f < F.rows(); ++f) {
    const int64_t deg = g.offsets[f + 1].item<int64_t>() - g.offsets[f].item<int64_t>();
    EXPECT_GE(deg, 1);
    EXPECT_LE(deg, 3);
  }
}

TEST(DifferenceNormLoss, AnalyticValue) {
  Eigen::MatrixXi F(2, 3);
  F << 0, 1, 2, 2, 1, 3;
  const FaceGraph g = face_graph(F);
  ASSERT_EQ(g.num_pairs(), 1);
  const at::Tensor P = torch::tensor({0.0, 0.0, 0.0, 3.0, 4.0, 0.0}, kF64).view({2, 3});
  const at::Tensor ref = torch::tensor({1.0, 0.0, 0.0}, kF64);
  const at::Tensor pw = torch::tensor({2.0}, kF64);
  const at::Tensor fw = torch::tensor({0.5, 0.25}, kF64);
  // l2: 2·‖(−3,−4)‖ + 0.5·‖(−1,0)‖ + 0.25·‖(2,4)‖
  EXPECT_NEAR(difference_norm_loss(P, g, pw, ref, fw, RegNorm::L2).item<double>(),
              2 * 5 + 0.5 * 1 + 0.25 * std::sqrt(20.0), 1e-14);
  EXPECT_NEAR(difference_norm_loss(P, g, pw, ref, fw, RegNorm::Squared).item<double>(), 2 * 25 + 0.5 + 0.25 * 20,
              1e-13);
  EXPECT_NEAR(difference_norm_loss(P, g, {}, ref, fw, RegNorm::L2).item<double>(), 0.5 + 0.25 * std::sqrt(20.0),
              1e-14);
  EXPECT_NEAR(difference_norm_loss(P, g, pw, {}, {}, RegNorm::L2).item<double>(), 10, 1e-14);
}

TEST(DifferenceNormLoss, ZeroDifferenceHasZeroGradient) {
  Eigen::MatrixXi F(2, 3);
  F << 0, 1, 2, 2, 1, 3;
  const FaceGraph g = face_graph(F);
  at::Tensor P = torch::ones({2, 6}, kF64).set_requires_grad(true);
  const at::Tensor L = difference_norm_loss(P, g, torch::ones({1}, kF64), torch::ones({6}, kF64),
                                            torch::ones({2}, kF64), RegNorm::L2);
  L.backward();
  EXPECT_EQ(L.item<double>(), 0.0);
  EXPECT_EQ(P.grad().abs().max().item<double>(), 0.0);
}

TEST(DifferenceNormLoss, Gradcheck) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  test::grid_mesh(4, 4, V, F);
  const FaceGraph g = face_graph(F);
  torch::manual_seed(4);
  const int64_t m = F.rows();
  const at::Tensor P0 = torch::randn({m, 6}, kF64);
  const at::Tensor pw = torch::rand({g.num_pairs()}, kF64);
  const at::Tensor fw = torch::rand({m}, kF64);
  const at::Tensor ref = torch::randn({6}, kF64);
  for (RegNorm norm : {RegNorm::L2, RegNorm::Squared}) {
    const auto r = test::gradcheck(
        [&](const torch::Tensor& P) { return difference_norm_loss(P, g, pw, ref, fw, norm); }, P0);
    EXPECT_LT(r.rel_error, 1e-6) << to_string(norm) << ": " << r.report;
  }
}

// The fused rotation + stretch pass must equal the two single calls it replaces bit for bit
// (value and both gradients), with and without identity terms, in both norms, including edges
// whose difference is exactly zero (the L2 subgradient 0).
TEST(DifferenceNormLossPair, BitIdenticalToTwoSingleCalls) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  test::grid_mesh(5, 4, V, F);
  const FaceGraph g = face_graph(F);
  const int64_t m = F.rows();
  torch::manual_seed(6);
  at::Tensor A0 = torch::randn({m, 6}, kF64), B0 = torch::randn({m, 6}, kF64);
  A0[1].copy_(A0[0]);  // faces 0 and 1 share an edge in the grid: a zero difference
  B0[3].copy_(B0[2]);
  const DifferenceTerms full_a{torch::rand({g.num_pairs()}, kF64), torch::randn({6}, kF64), torch::rand({m}, kF64)};
  DifferenceTerms full_b{torch::rand({g.num_pairs()}, kF64), torch::randn({6}, kF64), torch::rand({m}, kF64)};
  full_b.face_weights[4] = 0.0;  // a zero identity weight skips that face
  const DifferenceTerms pairs_a{full_a.pair_weights, {}, {}}, pairs_b{full_b.pair_weights, {}, {}};
  const DifferenceTerms faces_b{{}, full_b.reference, full_b.face_weights};
  struct Combo {
    const DifferenceTerms &a, &b;
  };
  const Combo combos[] = {{full_a, full_b}, {pairs_a, pairs_b}, {pairs_a, full_b}, {full_a, faces_b}};
  for (RegNorm norm : {RegNorm::L2, RegNorm::Squared}) {
    int c = 0;
    for (const Combo& combo : combos) {
      SCOPED_TRACE(to_string(norm) + " combination " + std::to_string(c++));
      const at::Tensor A1 = A0.clone().set_requires_grad(true), B1 = B0.clone().set_requires_grad(true);
      const at::Tensor single =
          difference_norm_loss(A1, g, combo.a.pair_weights, combo.a.reference, combo.a.face_weights, norm) +
          difference_norm_loss(B1, g, combo.b.pair_weights, combo.b.reference, combo.b.face_weights, norm);
      (3.5 * single).backward();
      const at::Tensor A2 = A0.clone().set_requires_grad(true), B2 = B0.clone().set_requires_grad(true);
      const at::Tensor fused = difference_norm_loss(A2, combo.a, B2, combo.b, g, norm);
      (3.5 * fused).backward();
      EXPECT_EQ(fused.item<double>(), single.item<double>());
      EXPECT_GT(fused.item<double>(), 0.0);
      EXPECT_TRUE(torch::equal(A2.grad(), A1.grad()));
      EXPECT_TRUE(torch::equal(B2.grad(), B1.grad()));
    }
  }
}

TEST(DifferenceNormLossPair, Gradcheck) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  test::grid_mesh(4, 4, V, F);
  const FaceGraph g = face_graph(F);
  torch::manual_seed(7);
  const int64_t m = F.rows();
  const at::Tensor A0 = torch::randn({m, 6}, kF64), B0 = torch::randn({m, 6}, kF64);
  const DifferenceTerms a{torch::rand({g.num_pairs()}, kF64), torch::randn({6}, kF64), torch::rand({m}, kF64)};
  const DifferenceTerms b{torch::rand({g.num_pairs()}, kF64), torch::randn({6}, kF64), torch::rand({m}, kF64)};
  for (RegNorm norm : {RegNorm::L2, RegNorm::Squared}) {
    const auto ra = test::gradcheck(
        [&](const torch::Tensor& A) { return difference_norm_loss(A, a, B0, b, g, norm); }, A0);
    EXPECT_LT(ra.rel_error, 1e-6) << to_string(norm) << " (A): " << ra.report;
    const auto rb = test::gradcheck(
        [&](const torch::Tensor& B) { return difference_norm_loss(A0, a, B, b, g, norm); }, B0);
    EXPECT_LT(rb.rel_error, 1e-6) << to_string(norm) << " (B): " << rb.report;
  }
}

TEST(DifferenceNormLossPair, RejectsBadInputs) {
  Eigen::MatrixXi F(2, 3);
  F << 0, 1, 2, 2, 1, 3;
  const FaceGraph g = face_graph(F);
  const DifferenceTerms t{torch::ones({1}, kF64), {}, {}};
  EXPECT_THROW(difference_norm_loss(torch::zeros({2, 6}, kF64), t, torch::zeros({2, 9}, kF64), t, g, RegNorm::L2),
               InvalidInput);
  EXPECT_THROW(difference_norm_loss(torch::zeros({3, 6}, kF64), t, torch::zeros({3, 6}, kF64), t, g, RegNorm::L2),
               InvalidInput);
  EXPECT_THROW(difference_norm_loss(torch::zeros({2, 6}), t, torch::zeros({2, 6}, kF64), t, g, RegNorm::L2),
               InvalidInput);
  const DifferenceTerms bad{torch::ones({2}, kF64), {}, {}};
  EXPECT_THROW(difference_norm_loss(torch::zeros({2, 6}, kF64), t, torch::zeros({2, 6}, kF64), bad, g, RegNorm::L2),
               InvalidInput);
}

TEST(HandlePoints, ValueAndGradcheck) {
  torch::manual_seed(5);
  const at::Tensor V0 = torch::randn({6, 3}, kF64);
  const at::Tensor corners = torch::tensor({0, 2, 4, 5, 1, 3}, torch::kInt64).view({2, 3});
  const at::Tensor bary = torch::tensor({0.2, 0.3, 0.5, 1.0, 0.0, 0.0}, kF64).view({2, 3});
  const at::Tensor P = handle_points(V0, corners, bary);
  EXPECT_TRUE(torch::allclose(P[0], 0.2 * V0[0] + 0.3 * V0[2] + 0.5 * V0[4]));
  EXPECT_TRUE(torch::allclose(P[1], V0[5]));
  const at::Tensor targets = torch::randn({2, 3}, kF64);
  const auto r = test::gradcheck(
      [&](const torch::Tensor& V) { return user_loss(handle_points(V, corners, bary), targets); }, V0);
  EXPECT_LT(r.rel_error, 1e-7) << r.report;
  EXPECT_THROW(handle_points(V0, torch::tensor({0, 1, 6}, torch::kInt64).view({1, 3}), bary.narrow(0, 0, 1)),
               InvalidInput);
}

}  // namespace
}  // namespace dragd3d
