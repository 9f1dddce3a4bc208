// Adan against a scalar transcription of the update rule, on the fused (float64) and the
// tensor-op (float32) paths, the learning-rate schedule, and the denominator the proximal step reads.
#include "dragd3d/deform/adan.h"

#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>
#include <vector>

#include "dragd3d/core/error.h"

namespace dragd3d {
namespace {

// θ_{k+1} for f(θ) = ½·c·θ² (gradient c·θ), written out independently of the optimiser.
std::vector<double> reference_adan(double theta, double c, double lr, int steps) {
  const double b1 = 0.98, b2 = 0.92, b3 = 0.99, eps = 1e-8;
  double m = 0, v = 0, n = 0, prev = 0;
  std::vector<double> out;
  for (int k = 1; k <= steps; ++k) {
    const double g = c * theta;
    if (k == 1) prev = g;
    m = b1 * m + (1 - b1) * g;
    v = b2 * v + (1 - b2) * (g - prev);
    const double u = g + b2 * (g - prev);
    n = b3 * n + (1 - b3) * u * u;
    const double mh = m / (1 - std::pow(b1, k)), vh = v / (1 - std::pow(b2, k)), nh = n / (1 - std::pow(b3, k));
    theta -= lr * (mh + b2 * vh) / (std::sqrt(nh) + eps);
    prev = g;
    out.push_back(theta);
  }
  return out;
}

void check_path(torch::Dtype dtype, double tol) {
  const std::vector<double> c = {0.5, 2.0, -1.0};
  torch::Tensor theta = torch::tensor({1.0, -0.7, 0.3}, torch::TensorOptions().dtype(dtype)).set_requires_grad(true);
  const torch::Tensor cc = torch::tensor(c, torch::TensorOptions().dtype(dtype));
  Adan opt({theta}, AdanOptions(0.05));
  std::vector<std::vector<double>> ref;
  for (int i = 0; i < 3; ++i) ref.push_back(reference_adan(theta[i].item<double>(), c[i], 0.05, 20));
  for (int k = 0; k < 20; ++k) {
    opt.zero_grad();
    (0.5 * cc * theta * theta).sum().backward();
    opt.step();
    for (int i = 0; i < 3; ++i) ASSERT_NEAR(theta[i].item<double>(), ref[i][k], tol) << "step " << k << " entry " << i;
  }
  EXPECT_EQ(opt.steps(), 20);
}

TEST(Adan, MatchesScalarReferenceFused) { check_path(torch::kFloat64, 1e-12); }
TEST(Adan, MatchesScalarReferenceTensorOps) { check_path(torch::kFloat32, 1e-5); }

TEST(Adan, DefaultsAndSchedule) {
  const AdanOptions o;
  EXPECT_EQ(o.lr(), 0.005);
  EXPECT_EQ(o.beta1(), 0.98);
  EXPECT_EQ(o.beta2(), 0.92);
  EXPECT_EQ(o.beta3(), 0.99);
  EXPECT_EQ(o.eps(), 1e-8);
  EXPECT_EQ(o.weight_decay(), 0);
  EXPECT_DOUBLE_EQ(adan_learning_rate(0.005, 0), 0.005);
  EXPECT_NEAR(adan_learning_rate(0.005, 2000), 0.005 * std::pow(10.0, -0.4), 1e-15);
}

TEST(Adan, SetLearningRate) {
  torch::Tensor x = torch::ones({2}, torch::kFloat64).set_requires_grad(true);
  Adan opt({x});
  opt.set_learning_rate(0.25);
  EXPECT_EQ(static_cast<const AdanOptions&>(opt.param_groups()[0].options()).lr(), 0.25);
}

// The proximal step's rows-only denominator: bit-equal to the whole-tensor one at every row, and
// refused before the first step and for a row out of range.
TEST(Adan, DenominatorRowsEqualsTheWholeDenominator) {
  torch::manual_seed(3);
  torch::Tensor x = torch::randn({50, 6}, torch::kFloat64).set_requires_grad(true);
  Adan opt({x});
  std::vector<double> out(12);
  EXPECT_THROW(opt.denominator_rows(x, {0, 1}, out.data()), InvalidInput);
  for (int k = 0; k < 3; ++k) {
    opt.zero_grad();
    (x.pow(4).sum() + x.sin().sum()).backward();
    opt.step();
  }
  const torch::Tensor whole = opt.denominator(x).contiguous();
  const std::vector<int64_t> rows = {49, 0, 17, 17};
  out.resize(rows.size() * 6);
  opt.denominator_rows(x, rows, out.data());
  for (size_t r = 0; r < rows.size(); ++r)
    for (int j = 0; j < 6; ++j)
      EXPECT_EQ(out[6 * r + j], whole[rows[r]][j].item<double>()) << "row " << rows[r] << ", column " << j;
  EXPECT_THROW(opt.denominator_rows(x, {50}, out.data()), InvalidInput);
}

}  // namespace
}  // namespace dragd3d
