// Bilinear texture sampling, differentiable in the texture and in the UVs.
// UV convention: OBJ's, v up: (u, v) = (0, 0) is the bottom-left corner of the image, so texel
// row 0 (the top of the PNG) is at v = 1. Texel (i, j) has its centre at
// u = (j + 0.5)/Wt, v = 1 − (i + 0.5)/Ht. No mip-mapping (renders at 512² of ≤ 2k textures
// alias slightly; the reference renders the same way with its default settings).
#pragma once

#include <ATen/core/Tensor.h>

#include <vector>

#include "dragd3d/render/render_backend.h"

namespace dragd3d {

/// What happens outside [0, 1]²: Repeat (OpenGL GL_REPEAT, the OBJ/MTL default) or Clamp
/// (GL_CLAMP_TO_EDGE).
enum class TextureWrap { Repeat, Clamp };

/// Samples `texture` [Ht, Wt, C] at `uv` [B, H, W, 2] bilinearly; pixels where rast's face id is 0
/// (background) get 0. `rast` [B, H, W, 4] from rasterize() (only its face id is read), or an
/// undefined tensor to sample every pixel. Returns [B, H, W, C] of texture's dtype.
/// Differentiable w.r.t. texture and uv (the uv gradient is the bilinear patch's slope; it is
/// zero across a clamped border). `backend`: render_backend.h.
/// \throw InvalidInput on wrong shapes, dtypes or devices.
at::Tensor texture_sample(const at::Tensor& texture, const at::Tensor& uv, const at::Tensor& rast,
                          TextureWrap wrap = TextureWrap::Repeat, RenderBackend backend = RenderBackend::Auto);

/// A texture array: K textures of their own sizes, their texels packed one after another (each
/// row-major, top row first), so one tensor holds them all and a multi-material mesh samples
/// every material's texture in one pass. No atlas: each layer wraps (Repeat) and filters within
/// itself, so UVs outside [0, 1]² and texels at a texture's border behave as with one texture.
struct TextureArray {
  at::Tensor texels;  ///< [T, C] floating, T = Σ_k Ht_k·Wt_k
  at::Tensor layout;  ///< [K, 3] int64 (CPU): (Ht_k, Wt_k, index of layer k's first texel)
};

/// Packs `textures` (each [Ht_k, Wt_k, C], same C, dtype and device) into a TextureArray; the
/// packing is differentiable (the gradient of texels flows back to each texture).
/// \throw InvalidInput on an empty list or mismatched channels/dtypes.
TextureArray pack_textures(const std::vector<at::Tensor>& textures);

/// Samples layer `layer[b, y, x]` of `textures` at `uv` [B, H, W, 2] bilinearly, as
/// texture_sample() does one texture; pixels whose layer is −1 get 0. `layer` [B, H, W] int64.
/// Returns [B, H, W, C]. Differentiable w.r.t. textures.texels and uv. `backend`: render_backend.h.
/// \throw InvalidInput on wrong shapes, dtypes or devices, or a layer index outside −1..K−1.
at::Tensor texture_sample(const TextureArray& textures, const at::Tensor& layer, const at::Tensor& uv,
                          TextureWrap wrap = TextureWrap::Repeat, RenderBackend backend = RenderBackend::Auto);

}  // namespace dragd3d
