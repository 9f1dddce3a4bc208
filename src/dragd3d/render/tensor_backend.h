// Internal: the tensor backend of the render operators after the rasteriser (render_backend.h):
// each a composition of plain ATen operations (gathers, index_add, where), so it runs on any
// device and autograd differentiates it. The public entry points (interpolate.h, texture.h,
// normals.h, shade.h, antialias.h) check the arguments and choose the backend; these functions
// take checked, contiguous tensors, indices as int64 on the data's device.
//
// Each computes in the precision the CPU kernel computes in (float64 where it accumulates or takes
// texel taps in double, the data's dtype where it does not), so the two backends agree to rounding:
// the CPU kernels stay the reference these are tested against (tests/render/tensor_backend_test.cpp).
#pragma once

#include <ATen/core/Tensor.h>

#include "dragd3d/render/shade.h"

namespace dragd3d::detail {

/// interpolate(): `attr` [Ba, n, C] (Ba = 1 or B), `rast` [B, H, W, 4], `tri` [F, 3].
at::Tensor interpolate_tensor(const at::Tensor& attr, const at::Tensor& rast, const at::Tensor& tri);

/// texture_sample() of a texture array: `texels` [T, C], `layout` [K, 3] (CPU), `layer` [B, H, W]
/// (−1: nothing), `uv` [B, H, W, 2].
at::Tensor texture_sample_tensor(const at::Tensor& texels, const at::Tensor& layout, const at::Tensor& layer,
                                 const at::Tensor& uv, bool repeat);

/// vertex_normals(): `V` [n, 3], `F` [m, 3].
at::Tensor vertex_normals_tensor(const at::Tensor& V, const at::Tensor& F);

/// shade(): attributes as shade() takes them, `tri` [m, 3], `rast` [B, H, W, 4], `light` [B, 3].
at::Tensor shade_tensor(const SurfaceAttributes& surface, const at::Tensor& tri, const at::Tensor& rast,
                        const at::Tensor& light, const ShadeParams& params);

/// antialias() (without the CPU kernel's culling, which does not change its output): `color`
/// [B, H, W, C], `rast` [B, H, W, 4] (no gradient), `clip` [B, V, 4], `tri` and `neighbors` [F, 3].
at::Tensor antialias_tensor(const at::Tensor& color, const at::Tensor& rast, const at::Tensor& clip,
                            const at::Tensor& tri, const at::Tensor& neighbors);

/// linear_to_srgb(): any shape.
at::Tensor linear_to_srgb_tensor(const at::Tensor& linear);

}  // namespace dragd3d::detail
