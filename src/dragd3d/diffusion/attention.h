// Ref: diffusers v0.24 src/diffusers/models/attention_processor.py (Attention, AttnProcessor,
//      AttnProcessor2_0), src/diffusers/models/attention.py (GEGLU via activations.py, FeedForward,
//      BasicTransformerBlock) and src/diffusers/models/transformer_2d.py (Transformer2DModel).
// Internal to the diffusion module: included only by its .cpp files (and the attention test).
#pragma once

#include <optional>

#include <torch/nn/module.h>
#include <torch/nn/modules/container/modulelist.h>
#include <torch/nn/modules/conv.h>
#include <torch/nn/modules/linear.h>
#include <torch/nn/modules/normalization.h>

#include "dragd3d/diffusion/attention_backend.h"

namespace dragd3d::diffusers {

/// Multi-head attention core on already projected tensors.
/// q [B, L, H·D], k and v [B, S, H·D] → [B, L, H·D]; scale = D^-0.5.
/// kClassic computes softmax(scale·q kᵀ) v with bmm (upcasting q, k to float32 when
/// `upcast_attention`, the scores when `upcast_softmax`), in blocks of query rows for large
/// inference calls on the CPU (detail::blocked_attention); kSdpa calls LibTorch's fused kernel.
at::Tensor scaled_dot_product_attention(const at::Tensor& q, const at::Tensor& k, const at::Tensor& v,
                                        int64_t heads, AttentionBackend backend,
                                        bool upcast_attention = false, bool upcast_softmax = false);

namespace detail {
/// kClassic's inference path on the CPU (float32/float64, no gradient needed, B·H·L·S scores above
/// dragd3d::attention_block_scores()): the same products and softmax per head, computed for blocks
/// of query rows whose [rows, S] scores stay a few MB and are reused, instead of one [B·H, L, S]
/// tensor (335 MB per sample and call in SD 2.1 at 64×64 latents) written and read three times.
/// In float32 the products are oneDNN 1×1 convolutions when dragd3d::onednn_products() is on.
at::Tensor blocked_attention(const at::Tensor& q, const at::Tensor& k, const at::Tensor& v, int64_t heads);
}  // namespace detail

/// The backend actually used for tensors on `device` (resolves kAuto).
AttentionBackend resolve_attention_backend(AttentionBackend backend, const at::Tensor& like);

struct AttentionOptions {
  int64_t query_dim = 0;
  int64_t cross_attention_dim = 0;  ///< 0: self-attention (= query_dim)
  int64_t heads = 8;
  int64_t dim_head = 64;
  bool bias = false;                ///< on to_q, to_k, to_v
  bool out_bias = true;             ///< on to_out.0
  bool upcast_attention = false;
  bool upcast_softmax = false;
  int64_t norm_num_groups = 0;      ///< > 0: a GroupNorm "group_norm" before the projections (VAE)
  double eps = 1e-5;                ///< of that GroupNorm
  bool residual_connection = false;
  double rescale_output_factor = 1.0;
};

/// Attention with to_q / to_k / to_v / to_out.0. Accepts [B, L, C] tokens, or [B, C, H, W]
/// feature maps (the VAE), which are flattened to tokens and restored.
class AttentionImpl : public torch::nn::Module {
 public:
  explicit AttentionImpl(const AttentionOptions& options);
  /// x [B, L, C] or [B, C, H, W]; context [B, S, Cc] or undefined (self-attention).
  at::Tensor forward(const at::Tensor& x, const at::Tensor& context = {});

  torch::nn::Linear to_q{nullptr}, to_k{nullptr}, to_v{nullptr};
  torch::nn::ModuleList to_out{nullptr};  ///< [Linear]; upstream's Dropout at index 1 has no state
  torch::nn::GroupNorm group_norm{nullptr};
  /// Unset: the process default (default_attention_backend()).
  std::optional<AttentionBackend> backend;

 private:
  AttentionOptions options_;
  torch::nn::Linear out_proj_{nullptr};
};
TORCH_MODULE(Attention);

/// Sets `backend` on every AttentionImpl under `root` (nullopt: the process default).
void set_attention_backend_recursive(torch::nn::Module& root, std::optional<AttentionBackend> backend);

/// GEGLU: proj = Linear(dim_in, 2·dim_out); h, gate = chunk(2); h · gelu(gate) (exact erf).
class GEGLUImpl : public torch::nn::Module {
 public:
  GEGLUImpl(int64_t dim_in, int64_t dim_out);
  at::Tensor forward(const at::Tensor& x);  // [..., dim_in] → [..., dim_out]
  torch::nn::Linear proj{nullptr};
};
TORCH_MODULE(GEGLU);

/// FeedForward with activation "geglu": net.0 = GEGLU(dim, 4·dim), net.1 = Dropout, net.2 = Linear(4·dim, dim).
class FeedForwardImpl : public torch::nn::Module {
 public:
  FeedForwardImpl(int64_t dim, int64_t mult = 4);
  at::Tensor forward(const at::Tensor& x);  // [B, L, dim] → [B, L, dim]
  torch::nn::ModuleList net{nullptr};

 private:
  GEGLU geglu_{nullptr};
  torch::nn::Linear out_{nullptr};
};
TORCH_MODULE(FeedForward);

/// BasicTransformerBlock (norm_type "layer_norm"): LN → self-attn → +, LN → cross-attn(context)
/// → +, LN → GEGLU feed-forward → +. LayerNorm eps 1e-5; to_q/k/v without bias.
class BasicTransformerBlockImpl : public torch::nn::Module {
 public:
  BasicTransformerBlockImpl(int64_t dim, int64_t heads, int64_t dim_head, int64_t cross_attention_dim,
                            bool upcast_attention);
  at::Tensor forward(const at::Tensor& x, const at::Tensor& context);  // [B, L, dim] → same

  torch::nn::LayerNorm norm1{nullptr}, norm2{nullptr}, norm3{nullptr};
  Attention attn1{nullptr}, attn2{nullptr};
  FeedForward ff{nullptr};
};
TORCH_MODULE(BasicTransformerBlock);

/// Transformer2DModel for continuous inputs: GroupNorm (eps 1e-6) → proj_in → blocks → proj_out
/// → + residual. use_linear_projection: Linear projections applied to [B, HW, C] tokens (SD 2.x);
/// otherwise 1×1 convs applied to the feature map before flattening (SD 1.x).
class Transformer2DModelImpl : public torch::nn::Module {
 public:
  Transformer2DModelImpl(int64_t num_attention_heads, int64_t attention_head_dim, int64_t in_channels,
                         int64_t num_layers, int64_t cross_attention_dim, int64_t norm_num_groups,
                         bool use_linear_projection, bool upcast_attention);
  /// x [B, C, H, W], context [B, S, Cc] → [B, C, H, W]
  at::Tensor forward(const at::Tensor& x, const at::Tensor& context);

  torch::nn::GroupNorm norm{nullptr};
  torch::nn::ModuleList transformer_blocks{nullptr};

 private:
  bool use_linear_projection_;
  int64_t inner_dim_;
  torch::nn::Linear proj_in_linear_{nullptr}, proj_out_linear_{nullptr};
  torch::nn::Conv2d proj_in_conv_{nullptr}, proj_out_conv_{nullptr};
};
TORCH_MODULE(Transformer2DModel);

}  // namespace dragd3d::diffusers
