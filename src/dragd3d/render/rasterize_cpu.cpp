// CPU rasteriser: fixed-point edge functions (watertight), row bands per view as tiles,
// at::parallel_for over (view, band); perspective-correct barycentrics from clip coordinates.
#include <ATen/ATen.h>
#include <ATen/Parallel.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <vector>

#include "dragd3d/render/rasterize_kernels.h"

namespace dragd3d::detail {

namespace {

constexpr int64_t kSub = 256;          // 8 sub-pixel bits
constexpr double kMaxScreen = 2097152;  // 2^21 pixels: keeps edge products inside int64
constexpr int kBand = 16;               // rows per tile

struct TriSetup {
  int64_t X[3], Y[3];  // fixed-point screen positions, positive orientation (maybe 1 <-> 2 swapped)
  double zn[3];        // NDC depth per (possibly swapped) corner
  int64_t area;        // twice the signed area, > 0
  int x0, x1, y0, y1;  // pixel range whose centres the bounding box may cover; x0 > x1: culled
  bool incl[3];        // tie rule per edge k (edge from corner k+1 to k+2)
};

// Tie rule: a pixel centre exactly on an edge belongs to the triangle for which this is true;
// for the same edge traversed the other way it is false, so shared edges are covered once.
inline bool tie_includes(int64_t dx, int64_t dy) { return dy < 0 || (dy == 0 && dx > 0); }

template <typename scalar_t>
void setup_triangle(const scalar_t* clip, const int64_t* tri, int64_t f, int H, int W, TriSetup& s) {
  s.x0 = 1;
  s.x1 = 0;
  double xs[3], ys[3], zn[3];
  for (int i = 0; i < 3; ++i) {
    const scalar_t* c = clip + tri[3 * f + i] * 4;
    const double w = c[3];
    if (!(w > 0)) return;
    xs[i] = (static_cast<double>(c[0]) / w + 1.0) * 0.5 * W;
    ys[i] = (static_cast<double>(c[1]) / w + 1.0) * 0.5 * H;
    zn[i] = static_cast<double>(c[2]) / w;
    if (!(std::abs(xs[i]) < kMaxScreen && std::abs(ys[i]) < kMaxScreen)) return;
  }
  int64_t X[3], Y[3];
  for (int i = 0; i < 3; ++i) {
    X[i] = std::llround(xs[i] * kSub);
    Y[i] = std::llround(ys[i] * kSub);
  }
  int64_t area = (X[1] - X[0]) * (Y[2] - Y[0]) - (Y[1] - Y[0]) * (X[2] - X[0]);
  if (area == 0) return;
  if (area < 0) {
    std::swap(X[1], X[2]);
    std::swap(Y[1], Y[2]);
    std::swap(zn[1], zn[2]);
    area = -area;
  }
  for (int i = 0; i < 3; ++i) {
    s.X[i] = X[i];
    s.Y[i] = Y[i];
    s.zn[i] = zn[i];
  }
  s.area = area;
  for (int k = 0; k < 3; ++k) {
    const int a = (k + 1) % 3, b = (k + 2) % 3;
    s.incl[k] = tie_includes(X[b] - X[a], Y[b] - Y[a]);
  }
  const int64_t xmin = std::min({X[0], X[1], X[2]}), xmax = std::max({X[0], X[1], X[2]});
  const int64_t ymin = std::min({Y[0], Y[1], Y[2]}), ymax = std::max({Y[0], Y[1], Y[2]});
  // Pixel x has its centre at x·kSub + kSub/2.
  auto first = [](int64_t lo) { return static_cast<int64_t>(std::ceil((lo - kSub / 2) / static_cast<double>(kSub))); };
  auto last = [](int64_t hi) { return static_cast<int64_t>(std::floor((hi - kSub / 2) / static_cast<double>(kSub))); };
  const int64_t px0 = std::max<int64_t>(first(xmin), 0), px1 = std::min<int64_t>(last(xmax), W - 1);
  const int64_t py0 = std::max<int64_t>(first(ymin), 0), py1 = std::min<int64_t>(last(ymax), H - 1);
  if (px0 > px1 || py0 > py1) return;
  s.x0 = static_cast<int>(px0);
  s.x1 = static_cast<int>(px1);
  s.y0 = static_cast<int>(py0);
  s.y1 = static_cast<int>(py1);
}

template <typename scalar_t>
void forward_impl(const at::Tensor& clip_t, const at::Tensor& tri_t, at::Tensor& rast_t) {
  const int64_t B = clip_t.size(0), NV = clip_t.size(1), NF = tri_t.size(0);
  const int H = static_cast<int>(rast_t.size(1)), W = static_cast<int>(rast_t.size(2));
  const scalar_t* clip = clip_t.data_ptr<scalar_t>();
  const int64_t* tri = tri_t.data_ptr<int64_t>();
  scalar_t* rast = rast_t.data_ptr<scalar_t>();
  const int bands = (H + kBand - 1) / kBand;

  std::unique_ptr<TriSetup[]> setup(new TriSetup[static_cast<size_t>(B * NF)]);  // no zero-fill: every entry is written
  at::parallel_for(0, B * NF, 2048, [&](int64_t begin, int64_t end) {
    for (int64_t i = begin; i < end; ++i) {
      const int64_t b = i / NF, f = i % NF;
      setup_triangle(clip + b * NV * 4, tri, f, H, W, setup[static_cast<size_t>(i)]);
    }
  });

  // Bin faces into bands (counting sort; each band's list stays in increasing face order).
  std::vector<int64_t> offsets(static_cast<size_t>(B * bands + 1), 0);
  for (int64_t b = 0; b < B; ++b)
    for (int64_t f = 0; f < NF; ++f) {
      const TriSetup& s = setup[static_cast<size_t>(b * NF + f)];
      if (s.x0 > s.x1) continue;
      for (int k = s.y0 / kBand; k <= s.y1 / kBand; ++k) ++offsets[static_cast<size_t>(b * bands + k + 1)];
    }
  for (size_t i = 1; i < offsets.size(); ++i) offsets[i] += offsets[i - 1];
  std::vector<int32_t> bins(static_cast<size_t>(offsets.back()));
  {
    std::vector<int64_t> fill(offsets.begin(), offsets.end() - 1);
    for (int64_t b = 0; b < B; ++b)
      for (int64_t f = 0; f < NF; ++f) {
        const TriSetup& s = setup[static_cast<size_t>(b * NF + f)];
        if (s.x0 > s.x1) continue;
        for (int k = s.y0 / kBand; k <= s.y1 / kBand; ++k)
          bins[static_cast<size_t>(fill[static_cast<size_t>(b * bands + k)]++)] = static_cast<int32_t>(f);
      }
  }

  at::parallel_for(0, B * bands, 1, [&](int64_t begin, int64_t end) {
    std::vector<double> zbuf(static_cast<size_t>(kBand * W));
    std::vector<int32_t> fid(static_cast<size_t>(kBand * W));
    for (int64_t tile = begin; tile < end; ++tile) {
      const int64_t b = tile / bands;
      const int band = static_cast<int>(tile % bands);
      const int row0 = band * kBand, row1 = std::min(H, row0 + kBand) - 1;
      std::fill(zbuf.begin(), zbuf.end(), std::numeric_limits<double>::infinity());
      std::fill(fid.begin(), fid.end(), -1);
      for (int64_t j = offsets[static_cast<size_t>(tile)]; j < offsets[static_cast<size_t>(tile + 1)]; ++j) {
        const int32_t f = bins[static_cast<size_t>(j)];
        const TriSetup& s = setup[static_cast<size_t>(b * NF + f)];
        const int ya = std::max(s.y0, row0), yb = std::min(s.y1, row1);
        int64_t dx[3], dy[3];
        for (int k = 0; k < 3; ++k) {
          const int a = (k + 1) % 3, c = (k + 2) % 3;
          dx[k] = s.X[c] - s.X[a];
          dy[k] = s.Y[c] - s.Y[a];
        }
        const double inv_area = 1.0 / static_cast<double>(s.area);
        for (int y = ya; y <= yb; ++y) {
          const int64_t py = y * kSub + kSub / 2, px = s.x0 * kSub + kSub / 2;
          int64_t E[3];
          for (int k = 0; k < 3; ++k) {
            const int a = (k + 1) % 3;
            E[k] = dx[k] * (py - s.Y[a]) - dy[k] * (px - s.X[a]);
          }
          double* zrow = zbuf.data() + static_cast<size_t>((y - row0) * W);
          int32_t* frow = fid.data() + static_cast<size_t>((y - row0) * W);
          for (int x = s.x0; x <= s.x1; ++x) {
            const bool in0 = E[0] > 0 || (E[0] == 0 && s.incl[0]);
            const bool in1 = E[1] > 0 || (E[1] == 0 && s.incl[1]);
            const bool in2 = E[2] > 0 || (E[2] == 0 && s.incl[2]);
            if (in0 && in1 && in2) {
              const double z = (static_cast<double>(E[0]) * s.zn[0] + static_cast<double>(E[1]) * s.zn[1] +
                                static_cast<double>(E[2]) * s.zn[2]) *
                               inv_area;
              if (z >= -1.0 && z <= 1.0 && z < zrow[x]) {
                zrow[x] = z;
                frow[x] = f;
              }
            }
            for (int k = 0; k < 3; ++k) E[k] -= dy[k] * kSub;
          }
        }
      }
      // Resolve: perspective-correct barycentrics in the face's own corner order.
      const scalar_t* cv = clip + b * NV * 4;
      for (int y = row0; y <= row1; ++y) {
        const double pyn = (y + 0.5) / H * 2.0 - 1.0;
        for (int x = 0; x < W; ++x) {
          scalar_t* out = rast + ((b * H + y) * W + x) * 4;
          const int32_t f = fid[static_cast<size_t>((y - row0) * W + x)];
          if (f < 0) {
            out[0] = out[1] = out[2] = out[3] = scalar_t(0);
            continue;
          }
          const double pxn = (x + 0.5) / W * 2.0 - 1.0;
          double X[3], Y[3], Wc[3], Z[3];
          for (int i = 0; i < 3; ++i) {
            const scalar_t* c = cv + tri[3 * f + i] * 4;
            X[i] = c[0];
            Y[i] = c[1];
            Z[i] = c[2];
            Wc[i] = c[3];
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
      }
    }
  });
}

template <typename scalar_t>
void backward_impl(const at::Tensor& clip_t, const at::Tensor& tri_t, const at::Tensor& rast_t,
                   const at::Tensor& grad_t, at::Tensor& gclip_t) {
  const int64_t B = clip_t.size(0), NV = clip_t.size(1);
  const int H = static_cast<int>(rast_t.size(1)), W = static_cast<int>(rast_t.size(2));
  const scalar_t* clip = clip_t.data_ptr<scalar_t>();
  const int64_t* tri = tri_t.data_ptr<int64_t>();
  const scalar_t* rast = rast_t.data_ptr<scalar_t>();
  const scalar_t* grad = grad_t.data_ptr<scalar_t>();
  const int nthreads = at::get_num_threads();
  const size_t per = static_cast<size_t>(B * NV * 4);
  std::vector<double> acc(per * static_cast<size_t>(nthreads), 0.0);
  at::parallel_for(0, B * H, 8, [&](int64_t begin, int64_t end) {
    double* g = acc.data() + per * static_cast<size_t>(at::get_thread_num());
    for (int64_t row = begin; row < end; ++row) {
      const int64_t b = row / H;
      const int y = static_cast<int>(row % H);
      const double pyn = (y + 0.5) / H * 2.0 - 1.0;
      for (int x = 0; x < W; ++x) {
        const int64_t p = (row * W + x) * 4;
        if (rast[p + 3] == scalar_t(0)) continue;
        const double gu = grad[p], gv = grad[p + 1];
        if (gu == 0.0 && gv == 0.0) continue;
        const int64_t f = static_cast<int64_t>(rast[p + 3]) - 1;
        const double pxn = (x + 0.5) / W * 2.0 - 1.0;
        double X[3], Y[3], Wc[3], gx[3] = {0, 0, 0}, gy[3] = {0, 0, 0}, gw[3] = {0, 0, 0};
        for (int i = 0; i < 3; ++i) {
          const scalar_t* c = clip + (b * NV + tri[3 * f + i]) * 4;
          X[i] = c[0];
          Y[i] = c[1];
          Wc[i] = c[3];
        }
        clip_barycentrics_backward(X, Y, Wc, pxn, pyn, gu, gv, gx, gy, gw);
        for (int i = 0; i < 3; ++i) {
          double* gi = g + (b * NV + tri[3 * f + i]) * 4;
          gi[0] += gx[i];
          gi[1] += gy[i];
          gi[3] += gw[i];
        }
      }
    }
  });
  scalar_t* out = gclip_t.data_ptr<scalar_t>();
  at::parallel_for(0, static_cast<int64_t>(per), 1 << 14, [&](int64_t begin, int64_t end) {
    for (int64_t i = begin; i < end; ++i) {
      double s = 0;
      for (int t = 0; t < nthreads; ++t) s += acc[per * static_cast<size_t>(t) + static_cast<size_t>(i)];
      out[i] += static_cast<scalar_t>(s);
    }
  });
}

}  // namespace

void rasterize_forward_cpu(const at::Tensor& clip, const at::Tensor& tri, at::Tensor& rast) {
  AT_DISPATCH_FLOATING_TYPES(clip.scalar_type(), "rasterize_forward_cpu",
                             [&] { forward_impl<scalar_t>(clip, tri, rast); });
}

void rasterize_backward_cpu(const at::Tensor& clip, const at::Tensor& tri, const at::Tensor& rast,
                            const at::Tensor& grad_rast, at::Tensor& grad_clip) {
  AT_DISPATCH_FLOATING_TYPES(clip.scalar_type(), "rasterize_backward_cpu",
                             [&] { backward_impl<scalar_t>(clip, tri, rast, grad_rast, grad_clip); });
}

}  // namespace dragd3d::detail
