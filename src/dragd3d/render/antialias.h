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
#pragma once

#include <ATen/core/Tensor.h>

namespace dragd3d {

/// For each face and each edge k (the edge opposite corner k, from corner k+1 to corner k+2),
/// the face sharing that edge, or −1 when the edge is a boundary or non-manifold (more than two
/// faces). `tri` [F, 3] int32/int64 (CPU). Returns [F, 3] int64.
at::Tensor edge_neighbors(const at::Tensor& tri);

/// Antialiases `color` [B, H, W, C] (already composited over the background) given `rast`
/// [B, H, W, 4] from rasterize(), `clip` [B, V, 4], `tri` [F, 3] and `neighbors` [F, 3] from
/// edge_neighbors(). Returns [B, H, W, C]. Differentiable w.r.t. color and clip.
/// \throw InvalidInput on wrong shapes, dtypes or devices.
at::Tensor antialias(const at::Tensor& color, const at::Tensor& rast, const at::Tensor& clip, const at::Tensor& tri,
                     const at::Tensor& neighbors);

}  // namespace dragd3d
