// diffusers::conv2d: the Winograd path gives the 3×3 convolution's values in both layouts the
// models pass, is taken exactly when it should be, and leaves the VAE's latents as they were.
#include "dragd3d/diffusion/conv2d.h"

#include <gtest/gtest.h>

#include <torch/torch.h>

#include <cmath>
#include <tuple>

#include "dragd3d/diffusion/attention_backend.h"
#include "dragd3d/diffusion/autoencoder_kl.h"

namespace dragd3d::diffusers {
namespace {

double rel(const at::Tensor& a, const at::Tensor& b) {
  return ((a.to(at::kDouble) - b.to(at::kDouble)).abs().max() / b.abs().max()).item<double>();
}

struct Winograd {  // a scoped set_winograd_convolutions
  explicit Winograd(bool on) : saved(winograd_convolutions()) { set_winograd_convolutions(on); }
  ~Winograd() { set_winograd_convolutions(saved); }
  Winograd(const Winograd&) = delete;
  Winograd& operator=(const Winograd&) = delete;
  bool saved;
};

#define SKIP_WITHOUT_WINOGRAD()                                                                   \
  if (!detail::winograd_available())                                                              \
  GTEST_SKIP() << "no oneDNN Winograd kernel on this build or CPU (it needs libdnnl-dev and "      \
                  "AVX-512): conv2d() is the module's forward"

// A 3×3 convolution (padding 1) with frozen weights, as the prior's VAE encoder has them.
torch::nn::Conv2d frozen_conv(int64_t C, int64_t O, bool bias = true) {
  torch::nn::Conv2d layer(torch::nn::Conv2dOptions(C, O, 3).padding(1).bias(bias));
  for (auto& p : layer->parameters()) p.requires_grad_(false);
  return layer;
}

// A two-level VAE (32 and 64 channels): at 128² its first level's resnets take the Winograd path.
AutoencoderKL small_vae() {
  AutoencoderKLConfig config;
  config.down_block_types = {"DownEncoderBlock2D", "DownEncoderBlock2D"};
  config.up_block_types = {"UpDecoderBlock2D", "UpDecoderBlock2D"};
  config.block_out_channels = {32, 64};
  config.layers_per_block = 2;
  return AutoencoderKL::from_config(config, 3);
}

TEST(Conv2d, WinogradPathEqualsTheConvolutionInBothLayouts) {
  SKIP_WITHOUT_WINOGRAD();
  torch::manual_seed(7);
  torch::NoGradGuard no_grad;
  // Sizes of the VAE and UNet at 64² and up, odd sizes (partial 4×4 tiles), no bias, a batch of 2.
  for (auto [B, C, O, H, W, bias] : {std::tuple{1, 32, 48, 128, 128, true}, {2, 16, 32, 131, 127, true},
                                     {1, 64, 16, 128, 160, false}, {2, 32, 32, 64, 64, true}}) {
    torch::nn::Conv2d layer(torch::nn::Conv2dOptions(C, O, 3).padding(1).bias(bias));
    const auto x = torch::randn({B, C, H, W});
    auto layer64 = torch::nn::Conv2d(torch::nn::Conv2dOptions(C, O, 3).padding(1).bias(bias));
    layer64->weight.set_data(layer->weight.to(at::kDouble));
    if (bias) layer64->bias.set_data(layer->bias.to(at::kDouble));
    const auto reference = layer64->forward(x.to(at::kDouble));
    const auto y = conv2d(layer, x);
    EXPECT_EQ(y.sizes(), reference.sizes());
    EXPECT_LT(rel(y, reference), 2e-5) << x.sizes();
    EXPECT_GT(rel(y, reference), 0.0) << "bit-equal to float64: not the float32 Winograd path?";
    // The dispatcher took the Winograd path: bit-equal to it, and not LibTorch's direct kernel.
    EXPECT_TRUE(torch::equal(y, detail::winograd_conv3x3(x, layer->weight, layer->bias)));
    EXPECT_FALSE(torch::equal(y, layer->forward(x)));
    // A channels-last input (set_channels_last models) gives a channels-last output, same values.
    const auto xl = x.contiguous(at::MemoryFormat::ChannelsLast);
    const auto yl = conv2d(layer, xl);
    EXPECT_TRUE(yl.is_contiguous(at::MemoryFormat::ChannelsLast));
    EXPECT_LT(rel(yl, reference), 2e-5);
  }
}

TEST(Conv2d, EverythingElseIsTheModuleForward) {
  torch::manual_seed(8);
  const auto x = torch::randn({1, 16, 128, 128});
  const auto same = [&](torch::nn::Conv2d layer, const at::Tensor& in) {
    torch::NoGradGuard no_grad;
    return torch::equal(conv2d(layer, in), layer->forward(in));
  };
  using O = torch::nn::Conv2dOptions;
  EXPECT_TRUE(same(torch::nn::Conv2d(O(16, 16, 3).padding(1).stride(2)), x));            // the down-samplers
  EXPECT_TRUE(same(torch::nn::Conv2d(O(16, 16, 1)), x));                                 // shortcuts
  EXPECT_TRUE(same(torch::nn::Conv2d(O(16, 16, 3).padding(1)), x.narrow(2, 0, 31)));     // under 64² pixels
  EXPECT_TRUE(same(torch::nn::Conv2d(O(3, 16, 3).padding(1)), torch::randn({1, 3, 128, 128})));  // conv_in: 3 channels
  EXPECT_TRUE(same(torch::nn::Conv2d(O(16, 8, 3).padding(1)), x));                      // 8 output channels
  EXPECT_TRUE(same(torch::nn::Conv2d(O(16, 16, 3).padding(1).padding_mode(torch::kReflect)), x));
  torch::nn::Conv2d layer(O(16, 16, 3).padding(1));
  {
    Winograd off(false);
    EXPECT_TRUE(same(layer, x));
  }
  // A gradient needed: autograd records the module's forward, and the input gradient flows.
  auto xg = x.clone().requires_grad_(true);
  auto y = conv2d(layer, xg);
  ASSERT_TRUE(y.requires_grad());
  EXPECT_TRUE(torch::equal(y.detach(), layer->forward(x).detach()));
  y.sum().backward();
  EXPECT_TRUE(xg.grad().defined());
}

// The transformed weights are kept for the next call, and never outlive a change of the weights:
// an in-place change (version), new storage (set_data) or a new layer transforms them again.
TEST(Conv2d, TransformedWeightsAreReusedUntilTheWeightsChange) {
  SKIP_WITHOUT_WINOGRAD();
  torch::manual_seed(10);
  torch::NoGradGuard no_grad;
  const auto x = torch::randn({1, 16, 128, 128});
  const auto direct = [&](torch::nn::Conv2d layer) { return layer->forward(x); };
  // Each transform drops the entries of layers that are gone (the other tests'), so from the first
  // call on the cache holds this test's live layer only.
  int64_t one_layer = 0;
  {
    torch::nn::Conv2d layer(torch::nn::Conv2dOptions(16, 24, 3).padding(1));
    const auto y1 = conv2d(layer, x);
    one_layer = detail::winograd_weight_cache_bytes();
    EXPECT_GT(one_layer, static_cast<int64_t>(layer->weight.nbytes())) << "4×4 or 6×6 tiles of the 3×3 weights";
    const auto y2 = conv2d(layer, x);
    EXPECT_TRUE(torch::equal(y1, y2));
    EXPECT_EQ(detail::winograd_weight_cache_bytes(), one_layer) << "the second call transforms nothing";
    EXPECT_LT(rel(y1, direct(layer)), 2e-5);

    layer->weight.mul_(-3);  // in place: the version changes, the storage does not
    const auto y3 = conv2d(layer, x);
    EXPECT_LT(rel(y3, direct(layer)), 2e-5) << "stale transformed weights after an in-place change";
    EXPECT_EQ(detail::winograd_weight_cache_bytes(), one_layer) << "the old entry is replaced";

    layer->weight.set_data(torch::randn({24, 16, 3, 3}));  // new storage
    EXPECT_LT(rel(conv2d(layer, x), direct(layer)), 2e-5) << "stale transformed weights after set_data";

    // Another input size of the same layer shares the transformed weights.
    const auto x2 = torch::randn({1, 16, 160, 128});
    EXPECT_LT(rel(conv2d(layer, x2), layer->forward(x2)), 2e-5);
    EXPECT_EQ(detail::winograd_weight_cache_bytes(), one_layer);
  }
  // The layer is gone: its entry is dropped when the next layer's weights are transformed.
  torch::nn::Conv2d other(torch::nn::Conv2dOptions(16, 24, 3).padding(1));
  EXPECT_LT(rel(conv2d(other, x), other->forward(x)), 2e-5);
  EXPECT_EQ(detail::winograd_weight_cache_bytes(), one_layer);
  // ... or at once by release_unused_winograd_weights(), which keeps the live ones.
  release_unused_winograd_weights();
  EXPECT_EQ(detail::winograd_weight_cache_bytes(), one_layer) << "a live layer's weights were dropped";
  {
    torch::nn::Conv2d gone(torch::nn::Conv2dOptions(16, 16, 3).padding(1));
    conv2d(gone, x);
    EXPECT_GT(detail::winograd_weight_cache_bytes(), one_layer);
  }
  release_unused_winograd_weights();
  EXPECT_EQ(detail::winograd_weight_cache_bytes(), one_layer) << "a destroyed layer's weights were kept";
}

// With no room for more transformed weights, convolutions under 128² pixels stay direct (a transform
// per call would cost more than Winograd saves there) and larger ones still take Winograd.
TEST(Conv2d, AFullWeightCacheKeepsSmallConvolutionsDirect) {
  SKIP_WITHOUT_WINOGRAD();
  torch::manual_seed(11);
  torch::NoGradGuard no_grad;
  struct Limit {  // scoped set_winograd_weight_cache_limit(0)
    Limit() { detail::set_winograd_weight_cache_limit(0); }
    ~Limit() { detail::set_winograd_weight_cache_limit(detail::kWinogradWeightCacheLimit); }
    Limit(const Limit&) = delete;
    Limit& operator=(const Limit&) = delete;
  } full;
  torch::nn::Conv2d layer(torch::nn::Conv2dOptions(16, 16, 3).padding(1));
  const auto small = torch::randn({1, 16, 64, 64}), large = torch::randn({1, 16, 128, 128});
  EXPECT_TRUE(torch::equal(conv2d(layer, small), layer->forward(small))) << "64²: direct while the cache is full";
  const auto y = conv2d(layer, large);
  EXPECT_FALSE(torch::equal(y, layer->forward(large))) << "128²: still the Winograd path";
  EXPECT_LT(rel(y, layer->forward(large)), 2e-5);
  EXPECT_EQ(detail::winograd_weight_cache_bytes(), 0) << "nothing kept past the limit";
}

// A small VAE at 128² (every resnet of its first level on the Winograd path): the posterior's mean
// agrees with the direct convolutions' to float32 rounding.
TEST(Conv2d, VaeLatentsAgreeWithTheDirectConvolutions) {
  SKIP_WITHOUT_WINOGRAD();
  const auto vae = small_vae();
  torch::manual_seed(9);
  const auto x = torch::rand({1, 3, 128, 128}) * 2 - 1;
  torch::NoGradGuard no_grad;
  const auto winograd = vae.encode(x).mean;
  at::Tensor direct;
  {
    Winograd off(false);
    direct = vae.encode(x).mean;
  }
  EXPECT_FALSE(torch::equal(winograd, direct));
  EXPECT_LT(rel(winograd, direct), 1e-4);
}

// Frozen weights under autograd (the prior's encoder, differentiated to its renders): the forward
// is the Winograd path's, and the input gradient, itself a Winograd convolution with the transposed
// weights, agrees with the direct convolution's gradient within 1e-5 of its scale, in both layouts.
TEST(Conv2d, FrozenWeightsTakeTheWinogradPathForTheInputGradientToo) {
  SKIP_WITHOUT_WINOGRAD();
  torch::manual_seed(12);
  for (auto [B, C, O, H, W, bias] : {std::tuple{1, 32, 48, 128, 128, true}, {2, 16, 24, 131, 67, true},
                                     {1, 48, 16, 64, 96, false}}) {
    torch::nn::Conv2d layer = frozen_conv(C, O, bias);
    const auto x = torch::randn({B, C, H, W});
    const auto g = torch::randn({B, O, H, W});
    // The reference: the module's forward and its autograd gradient in float64.
    torch::nn::Conv2d layer64(torch::nn::Conv2dOptions(C, O, 3).padding(1).bias(bias));
    layer64->weight.set_data(layer->weight.to(at::kDouble));
    if (bias) layer64->bias.set_data(layer->bias.to(at::kDouble));
    auto x64 = x.to(at::kDouble).requires_grad_(true);
    layer64->forward(x64).backward(g.to(at::kDouble));
    // The direct float32 path (Winograd off), which the gradient must agree with.
    auto xd = x.clone().requires_grad_(true);
    {
      Winograd off(false);
      conv2d(layer, xd).backward(g);
    }
    for (const bool channels_last : {false, true}) {
      const auto mf = channels_last ? at::MemoryFormat::ChannelsLast : at::MemoryFormat::Contiguous;
      auto xi = x.contiguous(mf).detach().requires_grad_(true);
      const auto y = conv2d(layer, xi);
      ASSERT_TRUE(y.requires_grad());
      {
        torch::NoGradGuard no_grad;
        EXPECT_TRUE(torch::equal(y.detach(), detail::winograd_conv3x3(xi, layer->weight, layer->bias)))
            << "the forward under autograd is not the Winograd path";
      }
      y.backward(g.contiguous(mf));
      ASSERT_TRUE(xi.grad().defined());
      EXPECT_EQ(xi.grad().sizes(), x.sizes());
      EXPECT_LT(rel(xi.grad(), xd.grad()), 1e-5) << x.sizes() << (channels_last ? " channels-last" : "");
      EXPECT_LT(rel(xi.grad(), x64.grad()), 1e-5) << x.sizes();
      EXPECT_FALSE(torch::equal(xi.grad(), xd.grad())) << "bit-equal to the direct gradient: not the Winograd path?";
      EXPECT_FALSE(layer->weight.grad().defined()) << "frozen weights got a gradient";
    }
  }
}

// The input gradient by central differences of L(x) = <g, conv2d(x)> along a random direction v,
// all on the Winograd path: <dL/dx, v> = (L(x + hv) − L(x − hv)) / 2h. L is linear in x, so with
// h = 1 the difference is exact but for rounding; a wrong flip or transpose is off by O(1).
TEST(Conv2d, FrozenWeightsInputGradientMatchesFiniteDifferences) {
  SKIP_WITHOUT_WINOGRAD();
  torch::manual_seed(13);
  torch::nn::Conv2d layer = frozen_conv(16, 20);
  const auto x = torch::randn({1, 16, 70, 65});
  const auto g = torch::randn({1, 20, 70, 65});
  const auto v = torch::randn_like(x);
  auto xi = x.clone().requires_grad_(true);
  const auto y = conv2d(layer, xi);
  {
    torch::NoGradGuard no_grad;
    ASSERT_TRUE(torch::equal(y.detach(), detail::winograd_conv3x3(x, layer->weight, layer->bias))) << "not the Winograd path";
  }
  y.backward(g);
  const double analytic = (xi.grad().to(at::kDouble) * v.to(at::kDouble)).sum().item<double>();
  torch::NoGradGuard no_grad;
  const auto L = [&](const at::Tensor& at) { return (conv2d(layer, at).to(at::kDouble) * g.to(at::kDouble)).sum().item<double>(); };
  const double h = 1.0;
  const double numeric = (L(x + h * v) - L(x - h * v)) / (2 * h);
  const double scale = (xi.grad().abs().to(at::kDouble) * v.abs().to(at::kDouble)).sum().item<double>();
  EXPECT_LT(std::abs(analytic - numeric), 1e-5 * scale) << analytic << " against " << numeric;
}

// The transposed weights are a second kept entry of the same weight: reused by the next backward,
// and transformed again after an in-place change of the weights (no stale gradient).
TEST(Conv2d, TransposedWeightsAreKeptAndFollowTheWeights) {
  SKIP_WITHOUT_WINOGRAD();
  torch::manual_seed(14);
  torch::nn::Conv2d layer = frozen_conv(16, 24);
  const auto x = torch::randn({1, 16, 128, 128});
  const auto g = torch::randn({1, 24, 128, 128});
  const auto direct_grad = [&] {
    Winograd off(false);
    auto xd = x.clone().requires_grad_(true);
    conv2d(layer, xd).backward(g);
    return xd.grad();
  };
  const auto winograd_grad = [&] {
    auto xi = x.clone().requires_grad_(true);
    conv2d(layer, xi).backward(g);
    return xi.grad();
  };
  {
    torch::NoGradGuard no_grad;
    conv2d(layer, x);  // the forward's entry only
  }
  const int64_t forward_only = detail::winograd_weight_cache_bytes();
  const auto g1 = winograd_grad();
  const int64_t both = detail::winograd_weight_cache_bytes();
  EXPECT_GT(both, forward_only) << "the transposed weights were not kept";
  EXPECT_TRUE(torch::equal(winograd_grad(), g1));
  EXPECT_EQ(detail::winograd_weight_cache_bytes(), both) << "the second backward transformed again";
  EXPECT_LT(rel(g1, direct_grad()), 1e-5);
  {
    torch::NoGradGuard no_grad;
    layer->weight.mul_(-2);
  }
  EXPECT_LT(rel(winograd_grad(), direct_grad()), 1e-5) << "stale transposed weights after an in-place change";
}

// A small VAE at 128² with frozen weights: the gradient of its latents to the image agrees with
// the direct convolutions' to float32 rounding, as the latents themselves do.
TEST(Conv2d, VaeInputGradientAgreesWithTheDirectConvolutions) {
  SKIP_WITHOUT_WINOGRAD();
  auto vae = small_vae();
  vae.set_requires_grad(false);
  torch::manual_seed(15);
  const auto x = torch::rand({1, 3, 128, 128}) * 2 - 1;
  const auto g = torch::randn({1, 4, 64, 64});
  const auto grad = [&](bool winograd) {
    Winograd on(winograd);
    auto xi = x.clone().requires_grad_(true);
    vae.encode(xi).mean.backward(g);
    return xi.grad();
  };
  const auto w = grad(true), d = grad(false);
  EXPECT_FALSE(torch::equal(w, d));
  EXPECT_LT(rel(w, d), 1e-4);
}

}  // namespace
}  // namespace dragd3d::diffusers
