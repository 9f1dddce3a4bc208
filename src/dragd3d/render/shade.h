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

namespace dragd3d {

struct ShadeParams {
  double ambient = 0.0;
  double light_power = 5.0;
  bool two_sided = false;                        ///< use |n̂·l̂| (for open meshes seen from behind)
  std::array<double, 3> background{0, 0, 0};    ///< linear RGB for uncovered pixels
};

/// Fused shading of every pixel. `albedo`, `normal` (interpolated, not necessarily unit) and
/// `position` (world) are [B, H, W, 3]; `rast` [B, H, W, 4] (face id only); `light` [B, 3] the
/// light (eye) position per view, no gradient. Returns linear RGB [B, H, W, 3]; background pixels
/// get params.background. Differentiable w.r.t. albedo, normal and position.
/// \throw InvalidInput on wrong shapes, dtypes or devices.
at::Tensor shade(const at::Tensor& albedo, const at::Tensor& normal, const at::Tensor& position,
                 const at::Tensor& rast, const at::Tensor& light, const ShadeParams& params);

/// sRGB encoding (IEC 61966-2-1) of linear values clamped to [0, 1]; any shape. The gradient is 0
/// where the input is clamped.
at::Tensor linear_to_srgb(const at::Tensor& linear);

/// sRGB decoding to linear (not differentiable; for textures and colours on load); any shape.
at::Tensor srgb_to_linear(const at::Tensor& srgb);

/// Scalar versions.
double linear_to_srgb(double linear);
double srgb_to_linear(double srgb);

}  // namespace dragd3d
