// Analytic silhouette antialiasing with gradients w.r.t. vertex positions, after Laine et al.
// 2020 ("Modular Primitives for High-Performance Differentiable Rendering", the antialias
// operation of nvdiffrast), implemented from the paper's description.
//
// For every pair of horizontally or vertically adjacent pixels showing different faces, the
// face in front (smaller depth; any face is in front of the background) is examined: if one of
// its edges crosses the segment between the two pixel centres and that edge is a silhouette edge
// (no neighbour across it in the mesh, or the neighbour lies on the same side of the edge in
// screen space, i.e. the surface folds away), the edge's crossing point t ∈ [0, 1] (in pixels
// from the front pixel's centre along the segment) decides a blend: when t > ½ the other pixel
// takes (t − ½) of the front pixel's colour, otherwise the front pixel takes (½ − t) of the
// other's. The colour change is linear in t, and t depends on the edge's two vertices, so the
// output is differentiable in the vertex positions exactly where visibility is not; a pixel
// crossing the edge as it moves keeps its value continuous (both sides give ½ at the switch).
// Geometric intersections between faces (no edge crossing) are not antialiased, as in the paper.
//
// Most pairs of different faces lie inside the surface, where no silhouette can be. So each view
// first marks the pixel pairs its silhouette edges can cross (rounding-safe, one pixel wider), and
// only marked pairs are examined; detail::antialias_every_pair skips this culling and gives the
// same output, bit for bit.
#pragma once

#include <ATen/core/Tensor.h>

#include "dragd3d/render/render_backend.h"

namespace dragd3d {

/// For each face and each edge k (the edge opposite corner k, from corner k+1 to corner k+2),
/// the face sharing that edge, or −1 when the edge is a boundary or non-manifold (more than two
/// faces). `tri` [F, 3] int32/int64 (CPU). Returns [F, 3] int64.
at::Tensor edge_neighbors(const at::Tensor& tri);

/// Every edge of the mesh once, as antialias() culls with them: [E, 4] int64 rows (i, j, k, q),
/// the edge's corners i, j, the third corner k of a face it belongs to, and the third corner q of
/// the face across it (−1 for a boundary or non-manifold edge). `neighbors` from edge_neighbors().
at::Tensor edge_records(const at::Tensor& tri, const at::Tensor& neighbors);

/// Antialiases `color` [B, H, W, C] (already composited over the background) given `rast`
/// [B, H, W, 4] from rasterize(), `clip` [B, V, 4], `tri` [F, 3], `neighbors` [F, 3] from
/// edge_neighbors() and `edges` from edge_records() (computed here when undefined; pass them to
/// render a mesh often; the tensor backend does not cull and needs none). Returns [B, H, W, C].
/// Differentiable w.r.t. color and clip. `backend`: render_backend.h (antialias_tensor.cpp).
/// \throw InvalidInput on wrong shapes, dtypes or devices.
at::Tensor antialias(const at::Tensor& color, const at::Tensor& rast, const at::Tensor& clip, const at::Tensor& tri,
                     const at::Tensor& neighbors, const at::Tensor& edges = {},
                     RenderBackend backend = RenderBackend::Auto);

namespace detail {

/// antialias() without its culling: every pair of adjacent pixels showing different faces is
/// examined, not only the pairs a silhouette edge of the view may cross. The same output; the
/// reference the culled version is tested against.
at::Tensor antialias_every_pair(const at::Tensor& color, const at::Tensor& rast, const at::Tensor& clip,
                                const at::Tensor& tri, const at::Tensor& neighbors);

}  // namespace detail

}  // namespace dragd3d
