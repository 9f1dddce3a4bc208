// Shading (DESIGN §1.6): albedo × (ambient + Lambert from a point light at the camera), the
// background, and the sRGB transfer function, as fused differentiable operators.
//
// Light model, chosen to match the released code's renderer (nvdiffmodeling's "diffuse" BSDF
// with light_power 5): radiance = albedo · (ambient + power · max(n̂·l̂, 0) / π), with l̂ the unit
// vector from the surface point to the light (= the camera's eye), no distance fall-off, and one-
// sided normals (back faces are black unless two_sided). The released code has no ambient term:
// ambient defaults to 0; previews may raise it. Shading happens in linear RGB; textures are
// decoded from sRGB on load and the image is encoded to sRGB at the end (linear_to_srgb).
#pragma once

#include <ATen/core/Tensor.h>

#include <array>
#include <vector>

#include "dragd3d/render/render_backend.h"

namespace dragd3d {

struct ShadeParams {
  double ambient = 0.0;
  double light_power = 5.0;
  bool two_sided = false;                        ///< use |n̂·l̂| (for open meshes seen from behind)
  std::array<double, 3> background{0, 0, 0};    ///< linear RGB for uncovered pixels
};

/// Where shade() finds a pixel's albedo: an image per pixel, or values per vertex (interpolated
/// like the positions) or per face.
enum class AlbedoSource { Pixel, Vertex, Face };

/// What shade() interpolates at each pixel. Every tensor is of rast's dtype.
struct SurfaceAttributes {
  at::Tensor positions;          ///< [n, 3] world positions of the vertices (indexed by `tri`)
  at::Tensor normals;            ///< [n, 3] vertex normals, or [m, 3] face normals when normals_per_face
  bool normals_per_face = false;
  at::Tensor albedo;             ///< [B, H, W, 3], [n, 3] or [m, 3] linear RGB, as albedo_source says
  AlbedoSource albedo_source = AlbedoSource::Face;
};

/// Shading of every pixel, fused with the interpolation of its attributes: the position and
/// normal (not necessarily unit; vertex normals are interpolated) and the albedo of the face
/// `rast` shows there, at its barycentrics. `tri` [m, 3] int64 vertex indices; `rast`
/// [B, H, W, 4] from rasterize(); `light` [B, 3] the light (eye) position per view, no gradient.
/// Returns linear RGB [B, H, W, 3]; background pixels get params.background. Differentiable
/// w.r.t. the positions, normals and albedo and w.r.t. rast's barycentrics (u, v). `backend`:
/// render_backend.h (`light` may stay on the CPU for either).
/// \throw InvalidInput on wrong shapes, dtypes or devices, or a face index out of range.
at::Tensor shade(const SurfaceAttributes& surface, const at::Tensor& tri, const at::Tensor& rast,
                 const at::Tensor& light, const ShadeParams& params, RenderBackend backend = RenderBackend::Auto);

/// sRGB encoding (IEC 61966-2-1) of linear values clamped to [0, 1]; any shape. The gradient is 0
/// where the input is clamped. `backend`: render_backend.h.
at::Tensor linear_to_srgb(const at::Tensor& linear, RenderBackend backend = RenderBackend::Auto);

/// sRGB decoding to linear (not differentiable; for textures and colours on load); any shape.
at::Tensor srgb_to_linear(const at::Tensor& srgb);

/// Scalar versions.
double linear_to_srgb(double linear);
double srgb_to_linear(double srgb);

}  // namespace dragd3d
