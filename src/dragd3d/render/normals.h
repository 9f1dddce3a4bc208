// Area-weighted vertex normals as one differentiable operator: each face adds its cross product
// (v1 − v0) × (v2 − v0) (twice its area times its unit normal) to its three corners, and the sums
// are normalised. The same as composing index_select, cross, index_add and a division in
// LibTorch, without the dozen [m, 3] temporaries and their backward passes.
#pragma once

#include <ATen/core/Tensor.h>

#include "dragd3d/render/render_backend.h"

namespace dragd3d {

/// Unit area-weighted vertex normals [n, 3] of positions `V` [n, 3] (float32/float64) and faces
/// `F` [m, 3] (int64); a vertex of no face or of zero summed normal gets the zero vector, and no
/// gradient. Differentiable w.r.t. V. `backend`: render_backend.h.
/// \throw InvalidInput on wrong shapes or an index out of range.
at::Tensor vertex_normals(const at::Tensor& V, const at::Tensor& F, RenderBackend backend = RenderBackend::Auto);

}  // namespace dragd3d
