// Which attention kernel the UNet and VAE attention layers use. A light header (no torch) so that
// the pipeline and the prior can pick the backend without including the module definitions.
#pragma once

namespace dragd3d {

enum class AttentionBackend {
  /// diffusers' classic AttnProcessor: scores = scale·(q kᵀ) (bmm, never `baddbmm(beta=0)` on an
  /// uninitialised buffer), softmax, bmm. The path the golden data was generated with.
  kClassic,
  /// LibTorch's fused scaled-dot-product attention: `at::_scaled_dot_product_attention` in 1.13,
  /// the public `at::scaled_dot_product_attention` in 2.x (flash / memory-efficient kernels on CUDA).
  kSdpa,
  /// kSdpa on CUDA tensors with LibTorch ≥ 2, kClassic otherwise.
  kAuto,
};

/// Process-wide default used by every attention layer whose model has not been given its own
/// backend (UNet2DConditionModel/AutoencoderKL::set_attention_backend). Initially kAuto.
void set_default_attention_backend(AttentionBackend backend);
AttentionBackend default_attention_backend();

/// Parses "classic" | "sdpa" | "auto". \throw InvalidInput naming the value.
AttentionBackend parse_attention_backend(const char* name);

}  // namespace dragd3d
