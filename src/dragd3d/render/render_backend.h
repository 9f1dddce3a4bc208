// Which implementation runs the render operators after the rasteriser (DESIGN §2 "Devices"), and
// which rasteriser runs: the CPU loops (the reference, the default on CPU tensors) or the tensor
// backend (plain ATen operations, device-generic: what CUDA tensors use, and selectable on the
// CPU so that the CPU tests run the very code a GPU runs). No torch here.
#pragma once

#include <string>

namespace dragd3d {

/// The implementation of interpolate(), texture_sample(), vertex_normals(), shade(), antialias()
/// and linear_to_srgb(). Auto: Cpu for CPU tensors, Tensor for any other device.
enum class RenderBackend { Auto, Cpu, Tensor };

/// The rasteriser: Auto runs the kernel of the tensors' device (the CUDA kernel for CUDA
/// tensors); Cpu rasterises on the host and moves only the [B, H, W, 4] buffer to the device (the
/// fallback where the CUDA rasteriser misbehaves); Cuda insists on the CUDA kernel.
enum class Rasterizer { Auto, Cpu, Cuda };

/// "auto", "cpu", "tensor". \throw InvalidInput naming `field` on another name.
RenderBackend parse_render_backend(const std::string& name, const std::string& field = "render_backend");
/// "auto", "cpu", "cuda". \throw InvalidInput naming `field` on another name.
Rasterizer parse_rasterizer(const std::string& name, const std::string& field = "rasterizer");
std::string to_string(RenderBackend backend);
std::string to_string(Rasterizer rasterizer);

namespace detail {

/// Whether `op` runs its tensor backend for tensors on a device of this kind (`cpu`: a CPU tensor).
/// \throw InvalidInput for RenderBackend::Cpu with a non-CPU tensor ("<op>: render_backend cpu
/// needs CPU tensors, got <device>").
bool use_tensor_backend(RenderBackend backend, bool cpu, const char* op, const std::string& device);

}  // namespace detail

}  // namespace dragd3d
