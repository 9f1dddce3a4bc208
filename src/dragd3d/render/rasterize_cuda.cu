// CUDA rasteriser (built only with -DDRAGD3D_CUDA=ON): the same fixed-point setup, tie rule and
// outputs as rasterize_cpu.cpp. One thread per (view, triangle) walks the triangle's pixel box
// and keeps the nearest fragment per pixel with a 64-bit atomicMin on (depth bits, face id), so
// equal depths go to the lower face index as on the CPU; one thread per pixel then resolves the
// perspective-correct barycentrics. Backward: one thread per pixel, atomicAdd into grad_clip.
// Tested against the CPU implementation by scripts/gpu-check.sh (its rasteriser stage).
#include <ATen/ATen.h>
#include <ATen/cuda/CUDAContext.h>
#include <c10/cuda/CUDAGuard.h>

#include <cstdint>

#include "dragd3d/render/rasterize_kernels.h"

namespace dragd3d::detail {

namespace {

constexpr long long kSub = 256;
constexpr double kMaxScreen = 2097152;
constexpr unsigned long long kEmpty = 0xFFFFFFFFFFFFFFFFull;

__device__ inline bool tie_includes(long long dx, long long dy) { return dy < 0 || (dy == 0 && dx > 0); }

// Order-preserving map of a float depth to uint32.
__device__ inline unsigned int depth_key(float z) {
  unsigned int u = __float_as_uint(z);
  return (u & 0x80000000u) ? ~u : (u | 0x80000000u);
}

template <typename scalar_t>
__global__ void raster_kernel(const scalar_t* __restrict__ clip, const int64_t* __restrict__ tri, int64_t B,
                              int64_t NV, int64_t NF, int H, int W, unsigned long long* __restrict__ zbuf) {
  const int64_t i = blockIdx.x * static_cast<int64_t>(blockDim.x) + threadIdx.x;
  if (i >= B * NF) return;
  const int64_t b = i / NF, f = i % NF;
  const scalar_t* cv = clip + b * NV * 4;
  double zn[3];
  long long X[3], Y[3];
  for (int k = 0; k < 3; ++k) {
    const scalar_t* c = cv + tri[3 * f + k] * 4;
    const double w = c[3];
    if (!(w > 0)) return;
    const double xs = (static_cast<double>(c[0]) / w + 1.0) * 0.5 * W;
    const double ys = (static_cast<double>(c[1]) / w + 1.0) * 0.5 * H;
    if (!(fabs(xs) < kMaxScreen && fabs(ys) < kMaxScreen)) return;
    X[k] = llrint(xs * kSub);
    Y[k] = llrint(ys * kSub);
    zn[k] = static_cast<double>(c[2]) / w;
  }
  long long area = (X[1] - X[0]) * (Y[2] - Y[0]) - (Y[1] - Y[0]) * (X[2] - X[0]);
  if (area == 0) return;
  if (area < 0) {
    long long t = X[1]; X[1] = X[2]; X[2] = t;
    t = Y[1]; Y[1] = Y[2]; Y[2] = t;
    const double z = zn[1]; zn[1] = zn[2]; zn[2] = z;
    area = -area;
  }
  long long dx[3], dy[3];
  bool incl[3];
  for (int k = 0; k < 3; ++k) {
    const int a = (k + 1) % 3, c = (k + 2) % 3;
    dx[k] = X[c] - X[a];
    dy[k] = Y[c] - Y[a];
    incl[k] = tie_includes(dx[k], dy[k]);
  }
  const long long xmin = min(X[0], min(X[1], X[2])), xmax = max(X[0], max(X[1], X[2]));
  const long long ymin = min(Y[0], min(Y[1], Y[2])), ymax = max(Y[0], max(Y[1], Y[2]));
  const int x0 = static_cast<int>(max(ceil((xmin - kSub / 2) / static_cast<double>(kSub)), 0.0));
  const int x1 = static_cast<int>(min(floor((xmax - kSub / 2) / static_cast<double>(kSub)), W - 1.0));
  const int y0 = static_cast<int>(max(ceil((ymin - kSub / 2) / static_cast<double>(kSub)), 0.0));
  const int y1 = static_cast<int>(min(floor((ymax - kSub / 2) / static_cast<double>(kSub)), H - 1.0));
  const double inv_area = 1.0 / static_cast<double>(area);
  for (int y = y0; y <= y1; ++y) {
    const long long py = y * kSub + kSub / 2;
    for (int x = x0; x <= x1; ++x) {
      const long long px = x * kSub + kSub / 2;
      long long E[3];
      bool in = true;
      for (int k = 0; k < 3; ++k) {
        const int a = (k + 1) % 3;
        E[k] = dx[k] * (py - Y[a]) - dy[k] * (px - X[a]);
        in = in && (E[k] > 0 || (E[k] == 0 && incl[k]));
      }
      if (!in) continue;
      const double z = (E[0] * zn[0] + E[1] * zn[1] + E[2] * zn[2]) * inv_area;
      if (z < -1.0 || z > 1.0) continue;
      const unsigned long long key =
          (static_cast<unsigned long long>(depth_key(static_cast<float>(z))) << 32) | static_cast<unsigned int>(f);
      atomicMin(zbuf + (b * H + y) * W + x, key);
    }
  }
}

template <typename scalar_t>
__global__ void resolve_kernel(const scalar_t* __restrict__ clip, const int64_t* __restrict__ tri, int64_t B,
                               int64_t NV, int H, int W, const unsigned long long* __restrict__ zbuf,
                               scalar_t* __restrict__ rast) {
  const int64_t p = blockIdx.x * static_cast<int64_t>(blockDim.x) + threadIdx.x;
  if (p >= B * H * W) return;
  scalar_t* out = rast + p * 4;
  const unsigned long long key = zbuf[p];
  if (key == kEmpty) {
    out[0] = out[1] = out[2] = out[3] = scalar_t(0);
    return;
  }
  const int64_t f = static_cast<int64_t>(key & 0xFFFFFFFFull);
  const int64_t b = p / (H * W);
  const int x = static_cast<int>(p % W), y = static_cast<int>((p / W) % H);
  const double pxn = (x + 0.5) / W * 2.0 - 1.0, pyn = (y + 0.5) / H * 2.0 - 1.0;
  double X[3], Y[3], Z[3], Wc[3];
  for (int i = 0; i < 3; ++i) {
    const scalar_t* c = clip + (b * NV + tri[3 * f + i]) * 4;
    X[i] = c[0]; Y[i] = c[1]; Z[i] = c[2]; Wc[i] = c[3];
  }
  double bc[3];
  if (!clip_barycentrics(X, Y, Wc, pxn, pyn, bc)) bc[0] = bc[1] = bc[2] = 1.0 / 3.0;
  const double zc = bc[0] * Z[0] + bc[1] * Z[1] + bc[2] * Z[2];
  const double wc = bc[0] * Wc[0] + bc[1] * Wc[1] + bc[2] * Wc[2];
  out[0] = static_cast<scalar_t>(bc[1]);
  out[1] = static_cast<scalar_t>(bc[2]);
  out[2] = static_cast<scalar_t>(zc / wc);
  out[3] = static_cast<scalar_t>(f + 1);
}

template <typename scalar_t>
__global__ void backward_kernel(const scalar_t* __restrict__ clip, const int64_t* __restrict__ tri, int64_t B,
                                int64_t NV, int H, int W, const scalar_t* __restrict__ rast,
                                const scalar_t* __restrict__ grad, scalar_t* __restrict__ gclip) {
  const int64_t p = blockIdx.x * static_cast<int64_t>(blockDim.x) + threadIdx.x;
  if (p >= B * H * W) return;
  if (rast[p * 4 + 3] == scalar_t(0)) return;
  const double gu = grad[p * 4], gv = grad[p * 4 + 1];
  if (gu == 0.0 && gv == 0.0) return;
  const int64_t f = static_cast<int64_t>(rast[p * 4 + 3]) - 1;
  const int64_t b = p / (H * W);
  const int x = static_cast<int>(p % W), y = static_cast<int>((p / W) % H);
  const double pxn = (x + 0.5) / W * 2.0 - 1.0, pyn = (y + 0.5) / H * 2.0 - 1.0;
  double X[3], Y[3], Wc[3], gx[3] = {0, 0, 0}, gy[3] = {0, 0, 0}, gw[3] = {0, 0, 0};
  for (int i = 0; i < 3; ++i) {
    const scalar_t* c = clip + (b * NV + tri[3 * f + i]) * 4;
    X[i] = c[0]; Y[i] = c[1]; Wc[i] = c[3];
  }
  clip_barycentrics_backward(X, Y, Wc, pxn, pyn, gu, gv, gx, gy, gw);
  for (int i = 0; i < 3; ++i) {
    scalar_t* g = gclip + (b * NV + tri[3 * f + i]) * 4;
    atomicAdd(g + 0, static_cast<scalar_t>(gx[i]));
    atomicAdd(g + 1, static_cast<scalar_t>(gy[i]));
    atomicAdd(g + 3, static_cast<scalar_t>(gw[i]));
  }
}

inline int blocks(int64_t n, int threads) { return static_cast<int>((n + threads - 1) / threads); }

}  // namespace

void rasterize_forward_cuda(const at::Tensor& clip, const at::Tensor& tri, at::Tensor& rast) {
  const c10::cuda::CUDAGuard guard(clip.device());
  const int64_t B = clip.size(0), NV = clip.size(1), NF = tri.size(0);
  const int H = static_cast<int>(rast.size(1)), W = static_cast<int>(rast.size(2));
  at::Tensor zbuf = at::full({B, H, W}, -1, clip.options().dtype(at::kLong));  // all bits set = empty
  auto stream = at::cuda::getCurrentCUDAStream();
  AT_DISPATCH_FLOATING_TYPES(clip.scalar_type(), "rasterize_forward_cuda", [&] {
    auto* zb = reinterpret_cast<unsigned long long*>(zbuf.data_ptr<int64_t>());
    if (B * NF > 0)
      raster_kernel<scalar_t><<<blocks(B * NF, 256), 256, 0, stream>>>(clip.data_ptr<scalar_t>(),
                                                                         tri.data_ptr<int64_t>(), B, NV, NF, H, W, zb);
    resolve_kernel<scalar_t><<<blocks(B * H * W, 256), 256, 0, stream>>>(
        clip.data_ptr<scalar_t>(), tri.data_ptr<int64_t>(), B, NV, H, W, zb, rast.data_ptr<scalar_t>());
  });
  C10_CUDA_KERNEL_LAUNCH_CHECK();
}

void rasterize_backward_cuda(const at::Tensor& clip, const at::Tensor& tri, const at::Tensor& rast,
                             const at::Tensor& grad_rast, at::Tensor& grad_clip) {
  const c10::cuda::CUDAGuard guard(clip.device());
  const int64_t B = clip.size(0), NV = clip.size(1);
  const int H = static_cast<int>(rast.size(1)), W = static_cast<int>(rast.size(2));
  auto stream = at::cuda::getCurrentCUDAStream();
  AT_DISPATCH_FLOATING_TYPES(clip.scalar_type(), "rasterize_backward_cuda", [&] {
    backward_kernel<scalar_t><<<blocks(B * H * W, 256), 256, 0, stream>>>(
        clip.data_ptr<scalar_t>(), tri.data_ptr<int64_t>(), B, NV, H, W, rast.data_ptr<scalar_t>(),
        grad_rast.data_ptr<scalar_t>(), grad_clip.data_ptr<scalar_t>());
  });
  C10_CUDA_KERNEL_LAUNCH_CHECK();
}

}  // namespace dragd3d::detail
