// The 3×3 convolutions of the diffusion models on the CPU: oneDNN's Winograd F(4×4, 3×3) where
// it has one. Internal to the diffusion module (includes torch).
#pragma once

#include <torch/nn/modules/conv.h>

namespace dragd3d::diffusers {

/// `layer->forward(x)`. On the CPU in float32 with no gradient needed, a 3×3 convolution with
/// stride 1, padding 1 and one group whose output has at least winograd_min_pixels() pixels runs as
/// oneDNN's Winograd F(4×4, 3×3) when this oneDNN has one for the CPU (AVX-512 on x86): 2.1–2.6×
/// the speed of the direct convolution LibTorch calls, for 4× fewer multiplications, and equal to it
/// within a few 1e-6 of the output's scale. Every other call (a gradient needed, another shape,
/// device or dtype, no Winograd kernel, set_winograd_convolutions(false)) is the module's forward.
at::Tensor conv2d(const torch::nn::Conv2d& layer, const at::Tensor& x);

namespace detail {
/// Whether this build and CPU have the Winograd path (oneDNN linked and its kernel available).
bool winograd_available();
/// The Winograd path of conv2d(), whatever the switch and size: x [B, C, H, W] float32 on the CPU,
/// weight [O, C, 3, 3], bias [O] or undefined; stride 1, padding 1. \throw std::runtime_error
/// where oneDNN has no such kernel.
at::Tensor winograd_conv3x3(const at::Tensor& x, const at::Tensor& weight, const at::Tensor& bias);
}  // namespace detail

}  // namespace dragd3d::diffusers
