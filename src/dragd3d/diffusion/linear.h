// The Linear layers of the diffusion models on the CPU: y = x Wᵀ + b through oneDNN.
// Internal to the diffusion module (includes torch).
#pragma once

#include <torch/nn/modules/linear.h>

namespace dragd3d::diffusers {

/// `layer->forward(x)`, computed on the CPU in float32 when no gradient is needed as a 1×1
/// convolution over the tokens: the [N, C] rows of x, read in place as a channels-last
/// [1, C, N, 1] image, give a channels-last [1, C_out, N, 1] output that is the [N, C_out] result.
/// oneDNN runs that convolution at 2× the speed of the OpenBLAS sgemm Debian's LibTorch calls for
/// a linear layer (bench/diffusion_bench's two GEMM ceilings). Every other call (a gradient
/// needed, another device or dtype, a LibTorch without oneDNN, dragd3d::onednn_products() off) is
/// the module's own forward (at::linear), which autograd records.
at::Tensor linear(const torch::nn::Linear& layer, const at::Tensor& x);

namespace detail {
/// The oneDNN path of linear(), whatever the switch: x [..., C] float32 on the CPU, no gradient.
at::Tensor linear_as_1x1_convolution(const at::Tensor& x, const at::Tensor& weight, const at::Tensor& bias);
}  // namespace detail

}  // namespace dragd3d::diffusers
