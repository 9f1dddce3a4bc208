// The 3×3 convolutions of the diffusion models on the CPU: oneDNN's Winograd F(4×4, 3×3) where
// it has one. Internal to the diffusion module (includes torch).
#pragma once

#include <torch/nn/modules/conv.h>

namespace dragd3d::diffusers {

/// `layer->forward(x)`. On the CPU in float32, a 3×3 convolution with stride 1, padding 1 and one
/// group runs as oneDNN's Winograd convolution (F(4×4, 3×3) for the models' shapes) when this
/// oneDNN has one for the CPU (AVX-512 on x86), it has at least 16 input and output channels and
/// its output at least 64² pixels: 2–3× the
/// speed of the direct convolution LibTorch calls, for 4× fewer multiplications, and equal to it
/// within a few 1e-6 of the output's scale. That holds with no gradient needed and under autograd
/// with frozen weights (the prior's VAE encoder, differentiated to its input): the input gradient
/// is then the same Winograd convolution of the output's gradient with the transposed weights
/// (WinogradConv3x3 in conv2d.cpp). Its weights (and those transposed) are transformed once and
/// kept (detail::winograd_weight_cache_bytes); where the cache is full, only outputs of 128² pixels
/// and more take the Winograd path (their weights then transformed on each call). Every other call
/// (weights that need a gradient, another shape, device or dtype, no Winograd kernel,
/// set_winograd_convolutions(false)) is the module's forward.
at::Tensor conv2d(const torch::nn::Conv2d& layer, const at::Tensor& x);

namespace detail {
/// Whether this build and CPU have the Winograd path (oneDNN linked and its kernel available).
bool winograd_available();
/// Bytes of transformed weights the Winograd path keeps: each convolution's weights in oneDNN's
/// Winograd format (4× their size for F(4×4, 3×3)), transformed on its first call and reused while
/// the weight tensor lives with the same storage and version (an in-place change or set_data
/// transforms them again); the input gradient's transposed weights are a second entry of the same
/// weight. Bounded by kWinogradWeightCacheLimit; entries of weights that no longer exist are dropped
/// at the next transform.
int64_t winograd_weight_cache_bytes();
/// The bound's default: the SD 2.1 UNet's weights (253 MiB) and the VAE encoder's at 512² with
/// their transposed copies for the input gradient (2 × 456 MiB).
inline constexpr int64_t kWinogradWeightCacheLimit = int64_t{3} << 29;
/// Sets that bound (tests); entries already kept stay.
void set_winograd_weight_cache_limit(int64_t bytes);
/// The Winograd path of conv2d(), whatever the switch and size: x [B, C, H, W] float32 on the CPU,
/// weight [O, C, 3, 3], bias [O] or undefined; stride 1, padding 1. \throw std::runtime_error
/// where oneDNN has no such kernel.
at::Tensor winograd_conv3x3(const at::Tensor& x, const at::Tensor& weight, const at::Tensor& bias);
}  // namespace detail

}  // namespace dragd3d::diffusers
