// Internal: device kernels of the rasteriser (CPU in rasterize_cpu.cpp, CUDA in
// rasterize_cuda.cu when DRAGD3D_CUDA is on). Inputs are checked, contiguous tensors.
#pragma once

#include <ATen/core/Tensor.h>

#if defined(__CUDACC__)
#define DRAGD3D_HOST_DEVICE __host__ __device__
#else
#define DRAGD3D_HOST_DEVICE
#endif

namespace dragd3d::detail {

/// Forward: fills rast [B, H, W, 4] (see rasterize()). `tri` is int64.
void rasterize_forward_cpu(const at::Tensor& clip, const at::Tensor& tri, at::Tensor& rast);
/// Backward of (u, v): grad_clip [B, V, 4] (zeroed by the caller) += d rast[..., 0:2] / d clip.
void rasterize_backward_cpu(const at::Tensor& clip, const at::Tensor& tri, const at::Tensor& rast,
                            const at::Tensor& grad_rast, at::Tensor& grad_clip);
#ifdef DRAGD3D_HAVE_CUDA
void rasterize_forward_cuda(const at::Tensor& clip, const at::Tensor& tri, at::Tensor& rast);
void rasterize_backward_cuda(const at::Tensor& clip, const at::Tensor& tri, const at::Tensor& rast,
                             const at::Tensor& grad_rast, at::Tensor& grad_clip);
#endif

/// Perspective-correct barycentrics of the pixel-centre ray (px, py) (NDC) through the triangle
/// with clip coordinates (x_i, y_i, w_i): with A_i = x_i − px·w_i and C_i = y_i − py·w_i, the
/// barycentrics are n / Σn with n = A × C (2D homogeneous rasterisation, Olano & Greer 1997).
/// Returns false when the triangle is degenerate for this ray.
template <typename T>
DRAGD3D_HOST_DEVICE inline bool clip_barycentrics(const T x[3], const T y[3], const T w[3], T px, T py, T b[3]) {
  const T A[3] = {x[0] - px * w[0], x[1] - px * w[1], x[2] - px * w[2]};
  const T C[3] = {y[0] - py * w[0], y[1] - py * w[1], y[2] - py * w[2]};
  const T n0 = A[1] * C[2] - A[2] * C[1], n1 = A[2] * C[0] - A[0] * C[2], n2 = A[0] * C[1] - A[1] * C[0];
  const T s = n0 + n1 + n2;
  if (s == T(0)) return false;
  b[0] = n0 / s;
  b[1] = n1 / s;
  b[2] = n2 / s;
  return true;
}

/// Backward of clip_barycentrics: given dL/db1 = gu and dL/db2 = gv (b0 = 1 − b1 − b2 carries
/// none separately), adds dL/dx_i, dL/dy_i, dL/dw_i.
template <typename T>
DRAGD3D_HOST_DEVICE inline void clip_barycentrics_backward(const T x[3], const T y[3], const T w[3], T px, T py, T gu, T gv, T gx[3],
                                       T gy[3], T gw[3]) {
  const T A[3] = {x[0] - px * w[0], x[1] - px * w[1], x[2] - px * w[2]};
  const T C[3] = {y[0] - py * w[0], y[1] - py * w[1], y[2] - py * w[2]};
  const T n[3] = {A[1] * C[2] - A[2] * C[1], A[2] * C[0] - A[0] * C[2], A[0] * C[1] - A[1] * C[0]};
  const T s = n[0] + n[1] + n[2];
  if (s == T(0)) return;
  const T b[3] = {n[0] / s, n[1] / s, n[2] / s};
  const T gb[3] = {T(0), gu, gv};
  const T gbb = gb[1] * b[1] + gb[2] * b[2];
  const T gn[3] = {(gb[0] - gbb) / s, (gb[1] - gbb) / s, (gb[2] - gbb) / s};
  // n = A × C: dL/dA = C × gn, dL/dC = gn × A.
  const T gA[3] = {C[1] * gn[2] - C[2] * gn[1], C[2] * gn[0] - C[0] * gn[2], C[0] * gn[1] - C[1] * gn[0]};
  const T gC[3] = {gn[1] * A[2] - gn[2] * A[1], gn[2] * A[0] - gn[0] * A[2], gn[0] * A[1] - gn[1] * A[0]};
  for (int i = 0; i < 3; ++i) {
    gx[i] += gA[i];
    gy[i] += gC[i];
    gw[i] += -px * gA[i] - py * gC[i];
  }
}

}  // namespace dragd3d::detail
