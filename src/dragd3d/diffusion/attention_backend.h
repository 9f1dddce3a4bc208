// Which kernels the attention layers of the UNet, the VAE and the text encoder use. A light header
// (no torch) so that the pipeline, the prior and the benchmarks can pick them without including the
// module definitions.
#pragma once

#include <cstdint>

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

/// The classic path's CPU inference (no gradient, float32/float64) computes attention in blocks of
/// query rows with at most this many scores each, whenever a call's B·H·L·S scores exceed it; the
/// block's buffers are reused. Initially 2²² (16 MB in float32); a value of INT64_MAX turns
/// blocking off. Values below 1 are taken as 1.
void set_attention_block_scores(int64_t scores);
int64_t attention_block_scores();

/// Whether CPU inference in float32 runs its matrix products as oneDNN 1×1 convolutions: the
/// Linear layers (diffusers::linear in linear.h) and the blocked attention's q kᵀ and p v;
/// otherwise as LibTorch's linear and mm (OpenBLAS on Debian). Initially on (when LibTorch has
/// oneDNN).
void set_onednn_products(bool on);
bool onednn_products();

/// Whether CPU inference in float32 runs the 3×3 convolutions of at least 64² output pixels (the
/// VAE at 256² and up, the UNet's 64×64 level) as oneDNN's Winograd F(4×4, 3×3) where this build
/// and CPU have it (oneDNN linked, AVX-512): diffusers::conv2d in conv2d.h. Initially on; winograd_convolutions() is false where
/// the kernel is missing.
void set_winograd_convolutions(bool on);
bool winograd_convolutions();

/// Whether the Winograd path also serves frozen-weight convolutions under autograd (the prior's
/// VAE encoder differentiated to its renders): the forward, and the input gradient as the same
/// Winograd convolution with the transposed weights. Initially on; off, those calls are the
/// module's forward and LibTorch's backward (the benchmarks' A/B).
void set_winograd_gradients(bool on);
bool winograd_gradients();

/// Frees the Winograd path's transformed weights (conv2d.h) of convolutions that no longer exist:
/// a destroyed model's, which would otherwise be freed only at the next transform, and the idle
/// workspaces of its calls. Called when a DiffusionPrior is destroyed and after each server job.
void release_unused_winograd_weights();

/// Parses "classic" | "sdpa" | "auto". \throw InvalidInput naming the value.
AttentionBackend parse_attention_backend(const char* name);

}  // namespace dragd3d
