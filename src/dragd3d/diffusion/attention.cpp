// Ref: diffusers v0.24 src/diffusers/models/attention_processor.py, attention.py, transformer_2d.py
#include "dragd3d/diffusion/attention.h"

#include <torch/torch.h>
#include <torch/version.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>

#include "dragd3d/core/check.h"
#include "dragd3d/core/interrupt.h"
#include "dragd3d/diffusion/interrupt_point.h"
#include "dragd3d/diffusion/linear.h"

namespace dragd3d {

namespace {
std::atomic<int> g_default_backend{static_cast<int>(AttentionBackend::kAuto)};
std::atomic<int64_t> g_block_scores{int64_t{1} << 22};
}  // namespace

void set_attention_block_scores(int64_t scores) { g_block_scores.store(std::max<int64_t>(scores, 1)); }
int64_t attention_block_scores() { return g_block_scores.load(); }

void set_default_attention_backend(AttentionBackend backend) {
  g_default_backend.store(static_cast<int>(backend));
}

AttentionBackend default_attention_backend() {
  return static_cast<AttentionBackend>(g_default_backend.load());
}

AttentionBackend parse_attention_backend(const char* name) {
  if (std::strcmp(name, "classic") == 0) return AttentionBackend::kClassic;
  if (std::strcmp(name, "sdpa") == 0) return AttentionBackend::kSdpa;
  if (std::strcmp(name, "auto") == 0) return AttentionBackend::kAuto;
  throw InvalidInput(fmt::format("attention backend '{}': expected classic, sdpa or auto", name));
}

}  // namespace dragd3d

namespace dragd3d::diffusers {

AttentionBackend resolve_attention_backend(AttentionBackend backend, const at::Tensor& like) {
  if (backend != AttentionBackend::kAuto) return backend;
#if TORCH_VERSION_MAJOR >= 2
  return like.is_cuda() ? AttentionBackend::kSdpa : AttentionBackend::kClassic;
#else
  (void)like;
  return AttentionBackend::kClassic;
#endif
}

at::Tensor scaled_dot_product_attention(const at::Tensor& q, const at::Tensor& k, const at::Tensor& v,
                                        int64_t heads, AttentionBackend backend, bool upcast_attention,
                                        bool upcast_softmax) {
  const int64_t B = q.size(0), L = q.size(1), S = k.size(1), C = q.size(2);
  DRAGD3D_CHECK(C % heads == 0, "attention: {} channels are not divisible by {} heads", C, heads);
  const int64_t D = C / heads;
  const double scale = 1.0 / std::sqrt(static_cast<double>(D));
  backend = resolve_attention_backend(backend, q);

  if (backend == AttentionBackend::kSdpa) {
    // [B, L, H·D] → [B, H, L, D]
    auto qh = q.view({B, L, heads, D}).transpose(1, 2);
    auto kh = k.view({B, S, heads, D}).transpose(1, 2);
    auto vh = v.view({B, S, heads, D}).transpose(1, 2);
#if TORCH_VERSION_MAJOR >= 2
    auto out = at::scaled_dot_product_attention(qh, kh, vh);  // default scale D^-0.5
#else
    auto out = std::get<0>(at::_scaled_dot_product_attention(qh, kh, vh));  // scale D^-0.5
#endif
    return out.transpose(1, 2).reshape({B, L, C});             // [B, L, H·D]
  }

  const auto dtype = q.scalar_type();
  const bool needs_grad =
      at::GradMode::is_enabled() && (q.requires_grad() || k.requires_grad() || v.requires_grad());
  if (q.device().is_cpu() && !needs_grad && (dtype == torch::kFloat32 || dtype == torch::kFloat64) &&
      B * heads * L * S > attention_block_scores())
    return detail::blocked_attention(q, k, v, heads);  // the upcasts are no-ops in these dtypes

  // Classic AttnProcessor. head_to_batch_dim: [B, L, H·D] → [B·H, L, D]
  auto qh = q.reshape({B, L, heads, D}).permute({0, 2, 1, 3}).reshape({B * heads, L, D});
  auto kh = k.reshape({B, S, heads, D}).permute({0, 2, 1, 3}).reshape({B * heads, S, D});
  auto vh = v.reshape({B, S, heads, D}).permute({0, 2, 1, 3}).reshape({B * heads, S, D});
  // Upcasting means "at least float32": a float64 model (gradient checks) stays float64.
  const auto upcast = dtype == torch::kFloat64 ? torch::kFloat64 : torch::kFloat32;
  if (upcast_attention) {
    qh = qh.to(upcast);
    kh = kh.to(upcast);
  }
  // get_attention_scores: upstream calls baddbmm(empty, q, kᵀ, beta=0, alpha=scale); with
  // Debian's torch 1.13 that lets NaNs from the uninitialised buffer through, so bmm then scale.
  auto scores = torch::bmm(qh, kh.transpose(1, 2));            // [B·H, L, S]
  scores.mul_(scale);
  if (upcast_softmax) scores = scores.to(upcast);
  auto probs = torch::softmax(scores, -1).to(dtype);
  auto out = torch::bmm(probs, vh);                             // [B·H, L, D]
  // batch_to_head_dim: [B·H, L, D] → [B, L, H·D]
  return out.view({B, heads, L, D}).permute({0, 2, 1, 3}).reshape({B, L, C});
}

namespace detail {

at::Tensor blocked_attention(const at::Tensor& q, const at::Tensor& k, const at::Tensor& v, int64_t heads) {
  const int64_t B = q.size(0), L = q.size(1), S = k.size(1), C = q.size(2), D = C / heads;
  DRAGD3D_CHECK(C % heads == 0, "attention: {} channels are not divisible by {} heads", C, heads);
  const double scale = 1.0 / std::sqrt(static_cast<double>(D));
  const auto q4 = q.contiguous().view({B, L, heads, D});
  const auto k4 = k.contiguous().view({B, S, heads, D});
  const auto v4 = v.contiguous().view({B, S, heads, D});
  auto out = at::empty({B, L, C}, q.options());
  auto o4 = out.view({B, L, heads, D});
  const int64_t rows = std::clamp<int64_t>(dragd3d::attention_block_scores() / std::max<int64_t>(S, 1), 1, L);
  auto probs = at::empty({rows, S}, q.options());
  // In float32 with oneDNN, both products are 1×1 convolutions (as diffusers::linear): a [n, K]
  // row-major block is a channels-last [1, K, n, 1] image, and a channels-last [1, N, n, 1] output
  // is the [n, N] product. kᵀ and vᵀ become the weights ([S, D, 1, 1] and [D, S, 1, 1]), copied
  // once per head. Otherwise the BLAS reads each head in place as a strided matrix.
  const bool onednn = q.scalar_type() == at::kFloat && dragd3d::onednn_products();
  auto scores = onednn ? at::Tensor() : at::empty({rows, S}, q.options());
  const auto as_image = [](const at::Tensor& m) {  // [n, K] contiguous → [1, K, n, 1] channels-last
    const int64_t n = m.size(0), K = m.size(1);
    return m.as_strided({1, K, n, 1}, {n * K, 1, K, K});
  };
  const auto as_rows = [](const at::Tensor& y) {  // [1, N, n, 1] → [n, N] (a view when channels-last)
    return y.permute({0, 2, 3, 1}).reshape({y.size(2), y.size(1)});
  };
  for (int64_t b = 0; b < B; ++b)
    for (int64_t h = 0; h < heads; ++h) {
      throw_if_interrupted();  // one attention layer of a large batch takes a second or more on a CPU
      const auto qh = q4.select(0, b).select(1, h);        // [L, D]
      const auto kh = k4.select(0, b).select(1, h);        // [S, D]
      const auto vh = v4.select(0, b).select(1, h);        // [S, D]
      auto oh = o4.select(0, b).select(1, h);              // [L, D]
      at::Tensor q_rows, k_weight, vt_weight;
      if (onednn) {
        q_rows = qh.contiguous();
        k_weight = kh.contiguous().view({S, D, 1, 1});
        vt_weight = vh.t().contiguous().view({D, S, 1, 1});
      }
      for (int64_t l0 = 0; l0 < L; l0 += rows) {
        const int64_t n = std::min(rows, L - l0);
        auto p = probs.narrow(0, 0, n);
        auto o = oh.narrow(0, l0, n);
        if (onednn) {
          auto s = as_rows(at::conv2d(as_image(q_rows.narrow(0, l0, n)), k_weight));  // q kᵀ
          s.mul_(scale);
          at::_softmax_out(p, s, 1, false);
          o.copy_(as_rows(at::conv2d(as_image(p), vt_weight)));                         // p v
        } else {
          auto s = scores.narrow(0, 0, n);
          at::mm_out(s, qh.narrow(0, l0, n), kh.t());        // as the classic path: q kᵀ, then scale
          s.mul_(scale);
          at::_softmax_out(p, s, 1, false);
          at::mm_out(o, p, vh);
        }
      }
    }
  return out;
}

}  // namespace detail

AttentionImpl::AttentionImpl(const AttentionOptions& o) : options_(o) {
  const int64_t inner = o.heads * o.dim_head;
  const int64_t ctx = o.cross_attention_dim > 0 ? o.cross_attention_dim : o.query_dim;
  if (o.norm_num_groups > 0)
    group_norm = register_module(
        "group_norm", torch::nn::GroupNorm(torch::nn::GroupNormOptions(o.norm_num_groups, o.query_dim).eps(o.eps)));
  to_q = register_module("to_q", torch::nn::Linear(torch::nn::LinearOptions(o.query_dim, inner).bias(o.bias)));
  to_k = register_module("to_k", torch::nn::Linear(torch::nn::LinearOptions(ctx, inner).bias(o.bias)));
  to_v = register_module("to_v", torch::nn::Linear(torch::nn::LinearOptions(ctx, inner).bias(o.bias)));
  out_proj_ = torch::nn::Linear(torch::nn::LinearOptions(inner, o.query_dim).bias(o.out_bias));
  to_out = register_module("to_out", torch::nn::ModuleList(out_proj_));
}

at::Tensor AttentionImpl::forward(const at::Tensor& x, const at::Tensor& context) {
  // 1. feature maps become tokens: [B, C, H, W] → [B, HW, C]
  const bool spatial = x.dim() == 4;
  int64_t B = x.size(0), C = 0, H = 0, W = 0;
  auto h = x;
  if (spatial) {
    C = x.size(1), H = x.size(2), W = x.size(3);
    h = x.view({B, C, H * W}).transpose(1, 2);
  }
  // 2. optional GroupNorm over channels
  if (group_norm) h = group_norm(h.transpose(1, 2)).transpose(1, 2);
  // 3. projections and attention
  const auto& ctx = context.defined() ? context : h;
  auto q = linear(to_q, h);                                             // [B, L, H·D]
  auto k = linear(to_k, ctx);                                           // [B, S, H·D]
  auto v = linear(to_v, ctx);
  auto a = scaled_dot_product_attention(q, k, v, options_.heads, backend.value_or(default_attention_backend()),
                                        options_.upcast_attention, options_.upcast_softmax);
  // 4. output projection (to_out.1 is dropout, a no-op here)
  auto out = linear(out_proj_, a);                                      // [B, L, C]
  if (spatial) out = out.transpose(-1, -2).reshape({B, C, H, W});
  if (options_.residual_connection) out = out + x;
  if (options_.rescale_output_factor != 1.0) out = out / options_.rescale_output_factor;
  return out;
}

void set_attention_backend_recursive(torch::nn::Module& root, std::optional<AttentionBackend> backend) {
  for (auto& child : root.modules(/*include_self=*/true))
    if (auto* a = child->as<AttentionImpl>()) a->backend = backend;
}

GEGLUImpl::GEGLUImpl(int64_t dim_in, int64_t dim_out) {
  proj = register_module("proj", torch::nn::Linear(dim_in, dim_out * 2));
}

at::Tensor GEGLUImpl::forward(const at::Tensor& x) {
  auto hg = linear(proj, x).chunk(2, -1);                              // 2 × [..., dim_out]
  return hg[0] * torch::gelu(hg[1]);                            // exact (erf) gelu
}

FeedForwardImpl::FeedForwardImpl(int64_t dim, int64_t mult) {
  const int64_t inner = dim * mult;
  geglu_ = GEGLU(dim, inner);
  out_ = torch::nn::Linear(inner, dim);
  net = register_module("net", torch::nn::ModuleList(geglu_, torch::nn::Dropout(0.0), out_));
}

at::Tensor FeedForwardImpl::forward(const at::Tensor& x) { return linear(out_, geglu_(x)); }

BasicTransformerBlockImpl::BasicTransformerBlockImpl(int64_t dim, int64_t heads, int64_t dim_head,
                                                     int64_t cross_attention_dim, bool upcast_attention) {
  using torch::nn::LayerNormOptions;
  AttentionOptions self;
  self.query_dim = dim, self.heads = heads, self.dim_head = dim_head, self.upcast_attention = upcast_attention;
  AttentionOptions cross = self;
  cross.cross_attention_dim = cross_attention_dim;
  norm1 = register_module("norm1", torch::nn::LayerNorm(LayerNormOptions({dim}).eps(1e-5)));
  attn1 = register_module("attn1", Attention(self));
  norm2 = register_module("norm2", torch::nn::LayerNorm(LayerNormOptions({dim}).eps(1e-5)));
  attn2 = register_module("attn2", Attention(cross));
  norm3 = register_module("norm3", torch::nn::LayerNorm(LayerNormOptions({dim}).eps(1e-5)));
  ff = register_module("ff", FeedForward(dim));
}

at::Tensor BasicTransformerBlockImpl::forward(const at::Tensor& x, const at::Tensor& context) {
  // 1. self-attention
  auto h = attn1(norm1(x)) + x;
  // 2. cross-attention on the text states
  h = attn2(norm2(h), context) + h;
  // 3. feed-forward
  return interrupt_point(ff(norm3(h)) + h);  // Ctrl-C between blocks, forward and backward
}

Transformer2DModelImpl::Transformer2DModelImpl(int64_t num_attention_heads, int64_t attention_head_dim,
                                               int64_t in_channels, int64_t num_layers,
                                               int64_t cross_attention_dim, int64_t norm_num_groups,
                                               bool use_linear_projection, bool upcast_attention)
    : use_linear_projection_(use_linear_projection), inner_dim_(num_attention_heads * attention_head_dim) {
  norm = register_module("norm", torch::nn::GroupNorm(
                                     torch::nn::GroupNormOptions(norm_num_groups, in_channels).eps(1e-6)));
  if (use_linear_projection) {
    proj_in_linear_ = register_module("proj_in", torch::nn::Linear(in_channels, inner_dim_));
  } else {
    proj_in_conv_ = register_module("proj_in", torch::nn::Conv2d(torch::nn::Conv2dOptions(in_channels, inner_dim_, 1)));
  }
  transformer_blocks = register_module("transformer_blocks", torch::nn::ModuleList());
  for (int64_t i = 0; i < num_layers; ++i)
    transformer_blocks->push_back(BasicTransformerBlock(inner_dim_, num_attention_heads, attention_head_dim,
                                                        cross_attention_dim, upcast_attention));
  if (use_linear_projection) {
    proj_out_linear_ = register_module("proj_out", torch::nn::Linear(inner_dim_, in_channels));
  } else {
    proj_out_conv_ = register_module("proj_out", torch::nn::Conv2d(torch::nn::Conv2dOptions(inner_dim_, in_channels, 1)));
  }
}

at::Tensor Transformer2DModelImpl::forward(const at::Tensor& x, const at::Tensor& context) {
  const int64_t B = x.size(0), H = x.size(2), W = x.size(3);
  // 1. input: norm, project, flatten to tokens                  // [B, HW, inner]
  auto h = norm(x);
  if (use_linear_projection_) {
    h = h.permute({0, 2, 3, 1}).reshape({B, H * W, x.size(1)});
    h = linear(proj_in_linear_, h);
  } else {
    h = proj_in_conv_(h);
    h = h.permute({0, 2, 3, 1}).reshape({B, H * W, inner_dim_});
  }
  // 2. blocks
  for (const auto& block : *transformer_blocks) h = block->as<BasicTransformerBlockImpl>()->forward(h, context);
  // 3. output: project, back to a feature map, residual          // [B, C, H, W]
  if (use_linear_projection_) {
    h = linear(proj_out_linear_, h);
    h = h.reshape({B, H, W, x.size(1)}).permute({0, 3, 1, 2}).contiguous();
  } else {
    h = h.reshape({B, H, W, inner_dim_}).permute({0, 3, 1, 2}).contiguous();
    h = proj_out_conv_(h);
  }
  return h + x;
}

}  // namespace dragd3d::diffusers
