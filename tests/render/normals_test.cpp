// vertex_normals(): the same values as the composition of LibTorch operators it replaces, unit
// length, the analytic normals of a sphere, and gradients against central finite differences.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <Eigen/Core>
#include <random>

#include "dragd3d/core/error.h"
#include "dragd3d/render/normals.h"
#include "render/render_fixtures.h"
#include "support/gradcheck.h"

namespace dragd3d {
namespace {

torch::Tensor composed_normals(const torch::Tensor& V, const torch::Tensor& F) {
  const torch::Tensor v0 = V.index_select(0, F.select(1, 0)), v1 = V.index_select(0, F.select(1, 1)),
                      v2 = V.index_select(0, F.select(1, 2));
  const torch::Tensor fn = torch::cross(v1 - v0, v2 - v0, 1);
  torch::Tensor vn = torch::zeros_like(V);
  for (int k = 0; k < 3; ++k) vn = vn.index_add(0, F.select(1, k), fn);
  return vn / vn.norm(2, 1, true).clamp_min(1e-20);
}

void noisy_sphere(Eigen::MatrixXd& V, Eigen::MatrixXi& F, int stacks, int slices) {
  test::uv_sphere(1.0, stacks, slices, V, F);
  std::mt19937 rng(2);
  std::normal_distribution<double> n(0.0, 0.03);
  for (Eigen::Index i = 0; i < V.rows(); ++i)
    for (int k = 0; k < 3; ++k) V(i, k) += n(rng);
}

TEST(VertexNormals, MatchTheComposedOperatorsAndTheSphere) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  test::uv_sphere(1.0, 40, 60, V, F);
  const torch::Tensor Vt = test::eigen_to_tensor(V), Ft = test::eigen_to_tensor(F.cast<double>()).to(torch::kLong);
  const torch::Tensor n = vertex_normals(Vt, Ft);
  EXPECT_LT((n - composed_normals(Vt, Ft)).abs().max().item<double>(), 1e-12);
  EXPECT_LT((n.norm(2, 1) - 1).abs().max().item<double>(), 1e-12);
  EXPECT_LT((n - Vt).abs().max().item<double>(), 0.02);  // a unit sphere's normal is its position (poles: 0.013)
  noisy_sphere(V, F, 12, 16);
  const torch::Tensor Vn = test::eigen_to_tensor(V, torch::kFloat32);
  const torch::Tensor Fn = test::eigen_to_tensor(F.cast<double>()).to(torch::kLong);
  EXPECT_LT((vertex_normals(Vn, Fn) - composed_normals(Vn, Fn)).abs().max().item<double>(), 1e-6);
}

TEST(VertexNormals, GradientsMatchFiniteDifferences) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  noisy_sphere(V, F, 6, 8);
  const torch::Tensor Ft = test::eigen_to_tensor(F.cast<double>()).to(torch::kLong);
  torch::Generator gen = at::detail::createCPUGenerator(5);
  const torch::Tensor w = torch::randn({V.rows(), 3}, gen, torch::kFloat64);
  auto f = [&](const torch::Tensor& x) { return (vertex_normals(x, Ft) * w).sum(); };
  const auto r = test::gradcheck(f, test::eigen_to_tensor(V), test::GradcheckOptions{});
  EXPECT_LT(r.rel_error, 1e-6) << r.report;
  EXPECT_GT(r.max_abs_numeric, 1e-2);
}

TEST(VertexNormals, RejectsAFaceIndexOutOfRange) {
  const torch::Tensor V = torch::zeros({3, 3}, torch::kFloat64);
  const torch::Tensor F = torch::tensor({0, 1, 3}, torch::kLong).reshape({1, 3});
  EXPECT_THROW(vertex_normals(V, F), InvalidInput);
}

}  // namespace
}  // namespace dragd3d
