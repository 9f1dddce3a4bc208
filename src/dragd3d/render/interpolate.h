// Differentiable interpolation of vertex (or corner) attributes over the rasterised image:
// out = (1 − u − v)·a[t0] + u·a[t1] + v·a[t2], gradients to the attributes and to (u, v).
#pragma once

#include <ATen/core/Tensor.h>

#include "dragd3d/render/render_backend.h"

namespace dragd3d {

/// Interpolates attributes at every covered pixel; background pixels get 0.
/// `attr` [n, C] (shared by all views) or [B, n, C], float32/float64 of rast's dtype.
/// `rast` [B, H, W, 4] from rasterize(). `tri` [F, 3] int32/int64 indices into attr's n (may
/// differ from the position indices, e.g. per-corner UVs). Returns [B, H, W, C].
/// Differentiable w.r.t. attr and rast (channels u, v). `backend`: render_backend.h.
/// \throw InvalidInput on wrong shapes, dtypes, devices or an index out of range.
at::Tensor interpolate(const at::Tensor& attr, const at::Tensor& rast, const at::Tensor& tri,
                       RenderBackend backend = RenderBackend::Auto);

}  // namespace dragd3d
