// Rasterisation of clip-space triangles into per-pixel face id, NDC depth and perspective-correct
// barycentrics (the visibility pass of DESIGN §2 render/), with the barycentrics differentiable
// w.r.t. the clip-space positions. CPU: tiled (row bands per view), multithreaded with
// at::parallel_for, watertight (fixed-point edge functions, 8 sub-pixel bits, a top-left style
// tie rule). CUDA (DRAGD3D_CUDA): render/rasterize_cuda.cu, same outputs.
#pragma once

#include <ATen/core/Tensor.h>

namespace dragd3d {

/// Rasterises triangles given in clip space (OpenGL: x, y, z in [−w, w] inside the frustum).
/// Pixel (x, y) samples NDC ((x + 0.5)/W·2 − 1, (y + 0.5)/H·2 − 1): row 0 is NDC y = −1.
/// `clip` [B, V, 4] float32 or float64 (x, y, z, w), CPU (or CUDA with DRAGD3D_CUDA); may
/// require grad. `tri` [F, 3] int32 or int64 vertex indices into V (two-sided: both windings are
/// drawn). Returns rast [B, H, W, 4] of clip's dtype: (u, v, z/w, face + 1) where u, v are the
/// perspective-correct barycentrics of corners 1 and 2 (corner 0 has 1 − u − v), z/w the NDC
/// depth and face + 1 = 0 marks background (then all four channels are 0). The face id is stored
/// as a float (exact below 2^24 faces). Nearest fragment wins; equal depths go to the lower face
/// index. Differentiable w.r.t. `clip` through (u, v); z/w and the visibility carry no gradient
/// (silhouette gradients come from antialias()). No near-plane clipping: triangles with a vertex
/// at w <= 0, or further than 2^21 pixels outside the image, are dropped; fragments outside
/// NDC z ∈ [−1, 1] are discarded.
/// \throw InvalidInput on wrong shapes, dtypes, devices or an index out of range.
at::Tensor rasterize(const at::Tensor& clip, const at::Tensor& tri, int height, int width);

/// True when this build has the CUDA rasteriser (DRAGD3D_CUDA), so CUDA tensors render on the GPU.
bool rasterize_has_cuda();

/// Clip-space positions of `V` [n, 3] for each view: [B, n, 4] = [V, 1] · MVP_bᵀ, differentiable
/// in V. `mvp` [B, 4, 4] of V's dtype (row-major world → clip matrices).
at::Tensor transform_to_clip(const at::Tensor& V, const at::Tensor& mvp);

}  // namespace dragd3d
