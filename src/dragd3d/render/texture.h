// Bilinear texture sampling, differentiable in the texture and in the UVs.
// UV convention: OBJ's, v up: (u, v) = (0, 0) is the bottom-left corner of the image, so texel
// row 0 (the top of the PNG) is at v = 1. Texel (i, j) has its centre at
// u = (j + 0.5)/Wt, v = 1 − (i + 0.5)/Ht. No mip-mapping (renders at 512² of ≤ 2k textures
// alias slightly; the reference renders the same way with its default settings).
#pragma once

#include <ATen/core/Tensor.h>

namespace dragd3d {

/// What happens outside [0, 1]²: Repeat (OpenGL GL_REPEAT, the OBJ/MTL default) or Clamp
/// (GL_CLAMP_TO_EDGE).
enum class TextureWrap { Repeat, Clamp };

/// Samples `texture` [Ht, Wt, C] at `uv` [B, H, W, 2] bilinearly; pixels where rast's face id is 0
/// (background) get 0. `rast` [B, H, W, 4] from rasterize() (only its face id is read), or an
/// undefined tensor to sample every pixel. Returns [B, H, W, C] of texture's dtype.
/// Differentiable w.r.t. texture and uv (the uv gradient is the bilinear patch's slope; it is
/// zero across a clamped border).
/// \throw InvalidInput on wrong shapes, dtypes or devices.
at::Tensor texture_sample(const at::Tensor& texture, const at::Tensor& uv, const at::Tensor& rast,
                          TextureWrap wrap = TextureWrap::Repeat);

}  // namespace dragd3d
