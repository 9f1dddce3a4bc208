// diffusers::linear: the oneDNN 1×1-convolution path gives the Linear layer's values for every
// token layout the models pass, and is taken exactly when it should be.
#include "dragd3d/diffusion/linear.h"

#include <gtest/gtest.h>

#include <torch/torch.h>

#include <tuple>

#include "onednn_products.h"

namespace dragd3d::diffusers {
namespace {

double rel(const at::Tensor& a, const at::Tensor& b) {
  return ((a - b).abs().max() / b.abs().max()).item<double>();
}

/// x Wᵀ + b in float64: the reference both paths are held to.
at::Tensor reference(const torch::nn::Linear& layer, const at::Tensor& x) {
  auto y = at::matmul(x.to(at::kDouble), layer->weight.to(at::kDouble).t());
  if (layer->bias.defined()) y = y + layer->bias.to(at::kDouble);
  return y;
}

TEST(Linear, OneDnnPathEqualsXWTransposedPlusB) {
  if (!at::hasMKLDNN()) GTEST_SKIP() << "this LibTorch has no oneDNN: linear() is the module's forward";
  torch::manual_seed(4);
  torch::NoGradGuard no_grad;
  // The models' layouts: [B, L, C] tokens, [B, C] time embeddings, 1-D, odd widths, no bias.
  for (auto [shape, cin, cout, bias] :
       {std::tuple{std::vector<int64_t>{2, 64, 40}, 40, 24, true}, {{3, 17}, 17, 33, true},
        {{77, 16}, 16, 16, false}, {{16}, 16, 5, true}, {{2, 3, 5, 8}, 8, 12, true}}) {
    torch::nn::Linear layer(torch::nn::LinearOptions(cin, cout).bias(bias));
    auto x = torch::randn(shape);
    const auto y = linear(layer, x);
    EXPECT_EQ(y.sizes(), layer->forward(x).sizes());
    EXPECT_LT(rel(y.to(at::kDouble), reference(layer, x)), 1e-6) << x.sizes();
    // The dispatcher took the oneDNN path: bit-equal to it.
    EXPECT_TRUE(torch::equal(y, detail::linear_as_1x1_convolution(x, layer->weight, layer->bias)));
    // A strided input (the VAE attention's transposed tokens) reads the same values.
    if (x.dim() == 3) {
      auto t = x.transpose(1, 2).contiguous().transpose(1, 2);
      ASSERT_FALSE(t.is_contiguous());
      EXPECT_TRUE(torch::equal(linear(layer, t), y));
    }
  }
}

TEST(Linear, GradientsDtypesAndTheSwitchKeepTheModuleForward) {
  torch::manual_seed(5);
  torch::nn::Linear layer(12, 7);
  auto x = torch::randn({4, 9, 12});
  // A gradient is needed (the parameters require one): autograd records the module's forward,
  // and the input gradient is Wᵀ summed over the outputs.
  {
    auto xg = x.clone().requires_grad_(true);
    auto y = linear(layer, xg);
    ASSERT_TRUE(y.requires_grad());
    EXPECT_TRUE(torch::equal(y.detach(), layer->forward(x).detach()));
    y.sum().backward();
    const auto expected = layer->weight.detach().sum(0).expand({4, 9, 12});
    EXPECT_LT(rel(xg.grad(), expected), 1e-6);
  }
  torch::NoGradGuard no_grad;
  // float64 (the gradient-check models) and the switch off: the module's forward, bit for bit.
  torch::nn::Linear layer64(12, 7);
  layer64->to(at::kDouble);
  auto x64 = x.to(at::kDouble);
  EXPECT_TRUE(torch::equal(linear(layer64, x64), layer64->forward(x64)));
  test::OneDnnProducts off(false);
  EXPECT_TRUE(torch::equal(linear(layer, x), layer->forward(x)));
}

}  // namespace
}  // namespace dragd3d::diffusers
