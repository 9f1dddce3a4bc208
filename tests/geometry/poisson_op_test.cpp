// Finite-difference check (float64) of a scalar loss on vertex positions w.r.t. the target
// Jacobians through the Poisson autograd function, soft and hard.
#include "dragd3d/geometry/poisson_op.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include "dragd3d/core/error.h"
#include "geometry_fixtures.h"
#include "support/gradcheck.h"

namespace dragd3d {
namespace {

torch::Tensor to_tensor(const JacobianStack& J) {
  return torch::from_blob(const_cast<double*>(J.data()), {J.rows() / 3, 3, 3}, torch::kFloat64).clone();
}

void check_gradient(BoundaryMode mode) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  test::grid_mesh(5, 4, V, F);
  // Lift the grid into 3D so every Jacobian has all components.
  for (int v = 0; v < V.rows(); ++v) V(v, 2) = 0.3 * std::sin(3 * V(v, 0)) * std::cos(2 * V(v, 1));
  std::vector<int> boundary;
  for (int v = 0; v < V.rows(); ++v)
    if (V(v, 0) == 0 || V(v, 1) == 0) boundary.push_back(v);
  auto solver = std::make_shared<const PoissonSolver>(V, F, PoissonOptions{mode, boundary});
  torch::manual_seed(3);
  const torch::Tensor M0 = to_tensor(solver->rest_jacobians()) + 0.2 * torch::randn({F.rows(), 3, 3}, torch::kFloat64);
  const torch::Tensor w = torch::randn({V.rows(), 3}, torch::kFloat64);
  auto loss = [&](const torch::Tensor& M) {
    const torch::Tensor X = poisson_solve(solver, M);
    return (w * X).sum() + (X * X).sum() * 0.5 + X.pow(3).sum() * 0.1;
  };
  const auto r = test::gradcheck(loss, M0, {.eps = 1e-6, .rtol = 1e-6, .max_entries = 1000});
  EXPECT_LE(r.rel_error, 1e-6) << r.report;
  EXPECT_GT(r.max_abs_numeric, 1e-3);
}

TEST(PoissonOp, GradientMatchesFiniteDifferencesSoft) { check_gradient(BoundaryMode::Soft); }
TEST(PoissonOp, GradientMatchesFiniteDifferencesHard) { check_gradient(BoundaryMode::Hard); }

TEST(PoissonOp, ForwardEqualsSolver) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  test::sphere_mesh(2, V, F);
  auto solver = std::make_shared<const PoissonSolver>(V, F);
  const torch::Tensor X = poisson_solve(solver, to_tensor(solver->rest_jacobians()));
  ASSERT_EQ(X.size(0), V.rows());
  const Eigen::MatrixXd E = solver->solve(solver->rest_jacobians());
  for (int v = 0; v < V.rows(); ++v)
    for (int r = 0; r < 3; ++r) EXPECT_EQ(X[v][r].item<double>(), E(v, r));
}

TEST(PoissonOp, RejectsWrongShapeAndDtype) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  test::sphere_mesh(1, V, F);
  auto solver = std::make_shared<const PoissonSolver>(V, F);
  try {
    poisson_solve(solver, torch::zeros({F.rows(), 3, 4}, torch::kFloat64));
    FAIL() << "no throw";
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("M must have shape [32, 3, 3], got 32, 3, 4"), std::string::npos) << e.what();
  }
  EXPECT_THROW(poisson_solve(solver, torch::zeros({F.rows(), 3, 3}, torch::kFloat32)), InvalidInput);
}

}  // namespace
}  // namespace dragd3d
