// The attention kernels: LibTorch's fused scaled-dot-product attention equals the classic
// bmm/softmax/bmm path (values and gradients), heads split the channels as diffusers does, and
// the VAE's spatial attention matches a direct computation.
#include "dragd3d/diffusion/attention.h"

#include <gtest/gtest.h>

#include <torch/torch.h>

#include <algorithm>
#include <cmath>
#include <tuple>

#include "dragd3d/core/check.h"
#include "dragd3d/core/error.h"
#include "onednn_products.h"

namespace dragd3d::diffusers {
namespace {

double rel(const at::Tensor& a, const at::Tensor& b) {
  return ((a - b).abs().max() / b.abs().max()).item<double>();
}

TEST(Attention, FusedEqualsClassicForwardAndBackward) {
  torch::manual_seed(0);
  for (auto [L, S, heads, dim] : {std::tuple{64, 64, 4, 32}, {100, 77, 5, 320}, {17, 3, 1, 8}}) {
    auto q = torch::randn({2, L, dim}, torch::requires_grad());
    auto k = torch::randn({2, S, dim}, torch::requires_grad());
    auto v = torch::randn({2, S, dim}, torch::requires_grad());
    auto g = torch::randn({2, L, dim});
    auto classic = scaled_dot_product_attention(q, k, v, heads, AttentionBackend::kClassic);
    auto gc = torch::autograd::grad({(classic * g).sum()}, {q, k, v});
    auto fused = scaled_dot_product_attention(q, k, v, heads, AttentionBackend::kSdpa);
    auto gf = torch::autograd::grad({(fused * g).sum()}, {q, k, v});
    EXPECT_EQ(fused.sizes(), (std::vector<int64_t>{2, L, dim}));
    EXPECT_LT(rel(fused, classic), 1e-6) << L << " " << S << " " << heads;
    for (int i = 0; i < 3; ++i) EXPECT_LT(rel(gf[i], gc[i]), 1e-5) << "grad " << i;
  }
}

TEST(Attention, ClassicIsPerHeadSoftmaxWithHeadDimScale) {
  torch::manual_seed(1);
  const int64_t heads = 2, D = 3;
  auto q = torch::randn({1, 4, heads * D}), k = torch::randn({1, 5, heads * D}), v = torch::randn({1, 5, heads * D});
  auto out = scaled_dot_product_attention(q, k, v, heads, AttentionBackend::kClassic);
  for (int64_t h = 0; h < heads; ++h) {
    auto qh = q[0].narrow(1, h * D, D), kh = k[0].narrow(1, h * D, D), vh = v[0].narrow(1, h * D, D);
    auto ref = torch::softmax(torch::mm(qh, kh.t()) / std::sqrt(static_cast<double>(D)), -1).mm(vh);
    EXPECT_LT(rel(out[0].narrow(1, h * D, D), ref), 1e-6);
  }
  // Upcasting is a no-op in float32.
  EXPECT_TRUE(torch::equal(out, scaled_dot_product_attention(q, k, v, heads, AttentionBackend::kClassic, true, true)));
}

// Restores the default block size when a test ends.
struct BlockScores {
  explicit BlockScores(int64_t n) : saved(attention_block_scores()) { set_attention_block_scores(n); }
  ~BlockScores() { set_attention_block_scores(saved); }
  int64_t saved;
};

TEST(Attention, BlockedInferenceEqualsTheWholeScoreMatrix) {
  torch::manual_seed(2);
  // Blocks of 7 (not dividing L), 1 and 19 + 1 query rows; one and several heads; a batch of 2;
  // the products as oneDNN convolutions (float32, the default) and as BLAS calls (switched off,
  // and float64). Each B·H·L·S is above its block, so the dispatcher takes the blocked path.
  for (auto [L, S, heads, dim, block] : {std::tuple{64, 50, 4, 32, 50 * 7}, {33, 77, 5, 40, 77}, {20, 9, 1, 8, 179}})
    for (auto [onednn, dtype] : {std::pair{true, at::kFloat}, {false, at::kFloat}, {true, at::kDouble}}) {
      test::OneDnnProducts products(onednn);
      const auto o = torch::TensorOptions().dtype(dtype);
      const double tol = dtype == at::kDouble ? 1e-12 : 4e-6;  // float32: rounding of K ≤ 77 sums
      auto q = torch::randn({2, L, dim}, o), k = torch::randn({2, S, dim}, o), v = torch::randn({2, S, dim}, o);
      at::Tensor whole;
      {
        BlockScores unblocked(int64_t{1} << 40);
        torch::NoGradGuard no_grad;
        whole = scaled_dot_product_attention(q, k, v, heads, AttentionBackend::kClassic);
      }
      BlockScores blocks(block);
      const auto blocked = detail::blocked_attention(q, k, v, heads);
      const std::string what = fmt::format("L {} S {} heads {} oneDNN {} {}", L, S, heads, onednn, c10::toString(dtype));
      EXPECT_EQ(blocked.sizes(), whole.sizes());
      EXPECT_LT(rel(blocked, whole), tol) << what;
      // A strided input (a slice of a wider tensor) reads the same values.
      auto wide = torch::randn({2, L, 2 * dim}, o);
      wide.narrow(2, 0, dim).copy_(q);
      EXPECT_LT(rel(detail::blocked_attention(wide.narrow(2, 0, dim), k, v, heads), whole), tol) << what;
      // Inference calls above the threshold take the blocked path; calls that need a gradient keep
      // the classic one (which autograd records), and give the same values.
      {
        torch::NoGradGuard no_grad;
        EXPECT_TRUE(torch::equal(scaled_dot_product_attention(q, k, v, heads, AttentionBackend::kClassic), blocked)) << what;
      }
      auto qg = q.clone().requires_grad_(true);
      auto with_grad = scaled_dot_product_attention(qg, k, v, heads, AttentionBackend::kClassic);
      EXPECT_TRUE(with_grad.requires_grad());
      EXPECT_LT(rel(with_grad.detach(), whole), tol) << what;
    }
}

TEST(Attention, AutoResolvesToClassicOnCpu) {
  auto t = torch::zeros({1});
  EXPECT_EQ(resolve_attention_backend(AttentionBackend::kAuto, t), AttentionBackend::kClassic);
  EXPECT_EQ(resolve_attention_backend(AttentionBackend::kSdpa, t), AttentionBackend::kSdpa);
  EXPECT_EQ(parse_attention_backend("sdpa"), AttentionBackend::kSdpa);
  EXPECT_THROW(parse_attention_backend("flash"), InvalidInput);
}

TEST(Attention, SpatialVaeAttentionMatchesDirectComputation) {
  torch::manual_seed(2);
  AttentionOptions o;
  o.query_dim = 8, o.heads = 1, o.dim_head = 8, o.bias = true, o.upcast_softmax = true;
  o.norm_num_groups = 2, o.eps = 1e-6, o.residual_connection = true;
  Attention attn(o);
  EXPECT_TRUE(attn->to_q->bias.defined());
  auto x = torch::randn({2, 8, 3, 5});
  torch::NoGradGuard no_grad;
  auto y = attn(x);
  // direct: tokens [B, HW, C] of the group-normed map
  auto n = torch::group_norm(x, 2, attn->group_norm->weight, attn->group_norm->bias, 1e-6);
  auto t = n.flatten(2).transpose(1, 2);
  auto q = attn->to_q(t), k = attn->to_k(t), v = attn->to_v(t);
  auto a = torch::softmax(torch::bmm(q, k.transpose(1, 2)) / std::sqrt(8.0), -1).bmm(v);
  auto ref = attn->to_out[0]->as<torch::nn::LinearImpl>()->forward(a).transpose(1, 2).reshape({2, 8, 3, 5}) + x;
  EXPECT_LT(rel(y, ref), 1e-6);
  attn->backend = AttentionBackend::kSdpa;
  EXPECT_LT(rel(attn(x), ref), 1e-6);
}

TEST(Attention, UNetAttentionHasBiasOnlyOnTheOutput) {
  BasicTransformerBlock block(16, 4, 4, 32, false);
  EXPECT_FALSE(block->attn1->to_q->bias.defined());
  EXPECT_FALSE(block->attn2->to_v->bias.defined());
  EXPECT_EQ(block->attn2->to_k->weight.sizes(), (std::vector<int64_t>{16, 32}));
  EXPECT_TRUE(block->attn1->to_out[0]->as<torch::nn::LinearImpl>()->bias.defined());
  auto names = block->named_parameters().keys();
  EXPECT_NE(std::find(names.begin(), names.end(), "ff.net.0.proj.weight"), names.end());
  EXPECT_NE(std::find(names.begin(), names.end(), "ff.net.2.bias"), names.end());
  EXPECT_EQ(block->ff->net[0]->as<GEGLUImpl>()->proj->weight.sizes(), (std::vector<int64_t>{128, 16}));
}

TEST(Attention, GegluGatesWithTheSecondHalf) {
  GEGLU g(2, 1);
  torch::NoGradGuard no_grad;
  g->proj->weight.copy_(torch::tensor({{1.0f, 0.0f}, {0.0f, 1.0f}}));
  g->proj->bias.zero_();
  auto x = torch::tensor({{3.0f, -0.5f}});
  const double gelu = -0.5 * 0.5 * (1 + std::erf(-0.5 / std::sqrt(2.0)));
  EXPECT_NEAR(g(x).item<double>(), 3.0 * gelu, 1e-6);
}

}  // namespace
}  // namespace dragd3d::diffusers
