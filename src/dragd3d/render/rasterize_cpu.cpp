// CPU rasteriser: fixed-point edge functions (watertight), row bands per view as tiles;
// perspective-correct barycentrics from clip coordinates. Each (view, vertex) is projected once,
// faces are set up and sorted into bands in parallel per chunk of faces, and the (view, band)
// tiles are handed to the threads one at a time.
#include <ATen/ATen.h>
#include <ATen/Parallel.h>

#include <algorithm>
#include <atomic>
#include <cstdint>
#include <cmath>
#include <limits>
#include <memory>
#include <utility>
#include <vector>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include "dragd3d/core/check.h"
#include "dragd3d/render/rasterize_kernels.h"

namespace dragd3d::detail {

namespace {

constexpr int64_t kSub = 256;          // 8 sub-pixel bits
constexpr double kMaxScreen = 2097152;  // 2^21 pixels: keeps edge products inside int64
constexpr int kBand = 16;               // rows per tile
constexpr int64_t kFaceChunk = 1024;    // faces per setup/binning task
constexpr int32_t kCulled = std::numeric_limits<int32_t>::min();  // ScreenXY::X of a dropped vertex

// One (view, vertex) in fixed-point screen space. |X|, |Y| < 2^21·kSub = 2^29, so int32 holds
// them and kCulled is never a valid position.
struct ScreenXY {
  int32_t X, Y;  // kCulled in X: w <= 0 (or NaN) or |screen| >= kMaxScreen
};

// Tie rule: a pixel centre exactly on an edge belongs to the triangle for which this is true;
// for the same edge traversed the other way it is false, so shared edges are covered once.
inline bool tie_includes(int64_t dx, int64_t dy) { return dy < 0 || (dy == 0 && dx > 0); }

// std::llround for |v| < 2^52 without the libm call: v − trunc(v) is exact, and halves round
// away from zero.
inline int64_t round_half_away(double v) {
  const int64_t t = static_cast<int64_t>(v);
  const double r = v - static_cast<double>(t);
  return t + static_cast<int64_t>(r >= 0.5) - static_cast<int64_t>(r <= -0.5);
}

template <typename scalar_t>
inline void project_vertex(const scalar_t* c, int H, int W, ScreenXY& xy, double& zn) {
  xy = {kCulled, 0};
  zn = 0;
  const double w = c[3];
  if (!(w > 0)) return;
  const double xs = (static_cast<double>(c[0]) / w + 1.0) * 0.5 * W;
  const double ys = (static_cast<double>(c[1]) / w + 1.0) * 0.5 * H;
  if (!(std::abs(xs) < kMaxScreen && std::abs(ys) < kMaxScreen)) return;
  xy.X = static_cast<int32_t>(round_half_away(xs * kSub));
  xy.Y = static_cast<int32_t>(round_half_away(ys * kSub));
  zn = static_cast<double>(c[2]) / w;
}

// Pixel x has its centre at x·kSub + kSub/2: the first centre >= lo is ceil((lo − kSub/2)/kSub),
// the last <= hi is floor((hi − kSub/2)/kSub); >> is floor division by kSub = 2^8.
inline int64_t first_centre(int64_t lo) { return (lo + kSub / 2 - 1) >> 8; }
inline int64_t last_centre(int64_t hi) { return (hi - kSub / 2) >> 8; }

// A face of one view in screen space, positively oriented, and the pixel range whose centres its
// bounding box may cover.
struct FaceBox {
  int64_t X[3], Y[3];  // corners 1 <-> 2 swapped when `swap`
  int64_t area;        // twice the signed area, > 0
  bool swap;
  int x0, x1, y0, y1;
};

// False when the face covers no pixel centre: a dropped corner, zero area, or no centre inside
// its clamped bounding box.
inline bool face_box(ScreenXY a, ScreenXY b, ScreenXY c, int H, int W, FaceBox& s) {
  if (a.X == kCulled || b.X == kCulled || c.X == kCulled) return false;
  const int64_t area = (int64_t{b.X} - a.X) * (int64_t{c.Y} - a.Y) - (int64_t{b.Y} - a.Y) * (int64_t{c.X} - a.X);
  if (area == 0) return false;
  // Selects rather than branches: the orientation is a coin flip for a two-sided mesh.
  const bool swap = area < 0;
  int64_t* X = s.X;
  int64_t* Y = s.Y;
  X[0] = a.X, Y[0] = a.Y;
  X[1] = swap ? c.X : b.X, Y[1] = swap ? c.Y : b.Y;
  X[2] = swap ? b.X : c.X, Y[2] = swap ? b.Y : c.Y;
  s.swap = swap;
  s.area = swap ? -area : area;
  const int64_t px0 = std::max<int64_t>(first_centre(std::min({X[0], X[1], X[2]})), 0);
  const int64_t px1 = std::min<int64_t>(last_centre(std::max({X[0], X[1], X[2]})), W - 1);
  const int64_t py0 = std::max<int64_t>(first_centre(std::min({Y[0], Y[1], Y[2]})), 0);
  const int64_t py1 = std::min<int64_t>(last_centre(std::max({Y[0], Y[1], Y[2]})), H - 1);
  if (px0 > px1 || py0 > py1) return false;
  s.x0 = static_cast<int>(px0);
  s.x1 = static_cast<int>(px1);
  s.y0 = static_cast<int>(py0);
  s.y1 = static_cast<int>(py1);
  return true;
}

// A face as the band loop reads it, one cache line, stored contiguously per (chunk of faces,
// view, band) so the loop reads runs of them; what is cheap to recompute from X, Y (area,
// bounding box, tie rules) is not stored.
struct alignas(64) BinnedFace {
  int32_t X[3], Y[3];  // FaceBox::X, Y (|X|, |Y| < 2^29)
  double zn[3];        // NDC depth per (possibly swapped) corner
  int32_t f;           // face index
  int32_t v[3];        // its vertices in the face's own corner order (for the resolve)
};
static_assert(sizeof(BinnedFace) == 64);

// Writes one 64-byte record; with SSE2 as a non-temporal store: the bins are written once and
// read much later, so fetching their lines before writing (a plain store) only costs bandwidth.
inline void store_line(BinnedFace* dst, const BinnedFace& src) {
#if defined(__SSE2__)
  const __m128i* s = reinterpret_cast<const __m128i*>(&src);
  __m128i* d = reinterpret_cast<__m128i*>(dst);
  for (int i = 0; i < 4; ++i) _mm_stream_si128(d + i, _mm_load_si128(s + i));
#else
  *dst = src;
#endif
}

inline void prefetch(const void* p) {
#if defined(__GNUC__)
  __builtin_prefetch(p);
#else
  (void)p;
#endif
}

// Orders the non-temporal stores before what follows (the end of a parallel region).
inline void store_fence() {
#if defined(__SSE2__)
  _mm_sfence();
#endif
}

// Runs body(i) for i in [0, n) on the at::parallel_for threads, handing out indices one at a
// time (at::parallel_for's OpenMP backend splits a range statically, which leaves a thread idle
// when the work per index is uneven, as it is per band).
template <typename Body>
void parallel_dynamic(int64_t n, const Body& body) {
  std::atomic<int64_t> next{0};
  at::parallel_for(0, std::max<int64_t>(1, std::min<int64_t>(n, at::get_num_threads())), 1, [&](int64_t, int64_t) {
    for (int64_t i = next.fetch_add(1, std::memory_order_relaxed); i < n; i = next.fetch_add(1, std::memory_order_relaxed))
      body(i);
  });
}

template <typename scalar_t>
void forward_impl(const at::Tensor& clip_t, const at::Tensor& tri_t, at::Tensor& rast_t) {
  const int64_t B = clip_t.size(0), NV = clip_t.size(1), NF = tri_t.size(0);
  const int H = static_cast<int>(rast_t.size(1)), W = static_cast<int>(rast_t.size(2));
  const scalar_t* clip = clip_t.data_ptr<scalar_t>();
  const int64_t* tri = tri_t.data_ptr<int64_t>();
  scalar_t* rast = rast_t.data_ptr<scalar_t>();
  const int bands = (H + kBand - 1) / kBand;
  DRAGD3D_CHECK(NV <= std::numeric_limits<int32_t>::max(), "rasterize: at most 2^31 - 1 vertices, got {}", NV);

  // Each (view, vertex) projected once (a vertex is shared by ~6 face corners), stored [NV][B] so
  // that the views of one corner share a cache line.
  std::unique_ptr<ScreenXY[]> xy(new ScreenXY[static_cast<size_t>(B * NV)]);
  std::unique_ptr<double[]> zn(new double[static_cast<size_t>(B * NV)]);
  at::parallel_for(0, NV, 2048, [&](int64_t begin, int64_t end) {
    for (int64_t v = begin; v < end; ++v)
      for (int64_t b = 0; b < B; ++b)
        project_vertex(clip + (b * NV + v) * 4, H, W, xy[static_cast<size_t>(v * B + b)], zn[static_cast<size_t>(v * B + b)]);
  });

  // Bin faces into bands, per chunk of faces (all views) in parallel: set up the chunk's faces
  // (in cache), then sort them by (view, band) with a counting sort. A band's list is the
  // chunks' lists one after the other, so it is in increasing face order (equal depths go to the
  // lower face index).
  const int64_t chunks = (NF + kFaceChunk - 1) / kFaceChunk;
  const int64_t tiles = B * bands;
  struct ChunkBins {
    std::unique_ptr<BinnedFace[]> faces;  // sorted by tile = b·bands + band
    std::vector<int64_t> start;           // [tiles + 1]: tile t is faces[start[t], start[t + 1])
  };
  std::vector<ChunkBins> cbins(static_cast<size_t>(chunks));
  parallel_dynamic(chunks, [&](int64_t c) {
    const int64_t f0 = c * kFaceChunk, f1 = std::min(NF, f0 + kFaceChunk);
    std::vector<BinnedFace> set;
    std::vector<std::pair<int32_t, int32_t>> span;  // tiles [first, last] of set[i]
    set.reserve(static_cast<size_t>(B * (f1 - f0)));
    span.reserve(static_cast<size_t>(B * (f1 - f0)));
    ChunkBins& cb = cbins[static_cast<size_t>(c)];
    cb.start.assign(static_cast<size_t>(tiles + 1), 0);
    FaceBox s;
    for (int64_t f = f0; f < f1; ++f) {
      const int64_t* v = tri + 3 * f;
      const ScreenXY* p0 = xy.get() + v[0] * B;
      const ScreenXY* p1 = xy.get() + v[1] * B;
      const ScreenXY* p2 = xy.get() + v[2] * B;
      for (int64_t b = 0; b < B; ++b) {
        if (!face_box(p0[b], p1[b], p2[b], H, W, s)) continue;
        BinnedFace& r = set.emplace_back();
        for (int i = 0; i < 3; ++i) {
          r.X[i] = static_cast<int32_t>(s.X[i]);
          r.Y[i] = static_cast<int32_t>(s.Y[i]);
          r.v[i] = static_cast<int32_t>(v[i]);
        }
        const int sw = s.swap;
        r.zn[0] = zn[static_cast<size_t>(v[0] * B + b)];
        r.zn[1] = zn[static_cast<size_t>(v[1 + sw] * B + b)];
        r.zn[2] = zn[static_cast<size_t>(v[2 - sw] * B + b)];
        r.f = static_cast<int32_t>(f);
        const int32_t t0 = static_cast<int32_t>(b * bands + s.y0 / kBand), t1 = static_cast<int32_t>(b * bands + s.y1 / kBand);
        span.emplace_back(t0, t1);
        for (int32_t t = t0; t <= t1; ++t) ++cb.start[static_cast<size_t>(t + 1)];
      }
    }
    for (size_t t = 1; t < cb.start.size(); ++t) cb.start[t] += cb.start[t - 1];
    cb.faces.reset(new BinnedFace[static_cast<size_t>(cb.start.back())]);  // every entry is written
    std::vector<int64_t> fill(cb.start.begin(), cb.start.end() - 1);
    for (size_t i = 0; i < set.size(); ++i)
      for (int32_t t = span[i].first; t <= span[i].second; ++t) store_line(&cb.faces[static_cast<size_t>(fill[static_cast<size_t>(t)]++)], set[i]);
    store_fence();
  });

  std::atomic<int64_t> next_tile{0};
  at::parallel_for(0, std::max<int64_t>(1, std::min<int64_t>(tiles, at::get_num_threads())), 1, [&](int64_t, int64_t) {
    std::vector<double> zbuf(static_cast<size_t>(kBand * W));
    std::vector<int32_t> fid(static_cast<size_t>(kBand * W));  // the winner's index in `list`
    std::vector<const BinnedFace*> list;                          // the tile's faces, in face order
    for (int64_t tile = next_tile.fetch_add(1, std::memory_order_relaxed); tile < tiles;
         tile = next_tile.fetch_add(1, std::memory_order_relaxed)) {
      const int64_t b = tile / bands;
      const int band = static_cast<int>(tile % bands);
      const int row0 = band * kBand, row1 = std::min(H, row0 + kBand) - 1;
      std::fill(zbuf.begin(), zbuf.end(), std::numeric_limits<double>::infinity());
      std::fill(fid.begin(), fid.end(), -1);
      list.clear();
      for (const ChunkBins& cb : cbins)
        for (int64_t i = cb.start[static_cast<size_t>(tile)]; i < cb.start[static_cast<size_t>(tile + 1)]; ++i)
          list.push_back(&cb.faces[static_cast<size_t>(i)]);
      const int32_t nlist = static_cast<int32_t>(list.size());
      for (int32_t j = 0; j < nlist; ++j) {
        if (j + 8 < nlist) prefetch(list[j + 8]);  // the bins were written past the cache
        const BinnedFace& s = *list[j];
        int64_t X[3], Y[3], dx[3], dy[3], excl[3];
        for (int i = 0; i < 3; ++i) {
          X[i] = s.X[i];
          Y[i] = s.Y[i];
        }
        for (int k = 0; k < 3; ++k) {
          const int a = (k + 1) % 3, c = (k + 2) % 3;
          dx[k] = X[c] - X[a];
          dy[k] = Y[c] - Y[a];
          excl[k] = tie_includes(dx[k], dy[k]) ? 0 : 1;
        }
        const int64_t area = (X[1] - X[0]) * (Y[2] - Y[0]) - (Y[1] - Y[0]) * (X[2] - X[0]);
        const double inv_area = 1.0 / static_cast<double>(area);
        const int x0 = static_cast<int>(std::max<int64_t>(first_centre(std::min({X[0], X[1], X[2]})), 0));
        const int x1 = static_cast<int>(std::min<int64_t>(last_centre(std::max({X[0], X[1], X[2]})), W - 1));
        const int ya = static_cast<int>(std::max<int64_t>(first_centre(std::min({Y[0], Y[1], Y[2]})), row0));
        const int yb = static_cast<int>(std::min<int64_t>(last_centre(std::max({Y[0], Y[1], Y[2]})), row1));
        for (int y = ya; y <= yb; ++y) {
          const int64_t py = y * kSub + kSub / 2, px = x0 * kSub + kSub / 2;
          int64_t E[3];
          for (int k = 0; k < 3; ++k) {
            const int a = (k + 1) % 3;
            E[k] = dx[k] * (py - Y[a]) - dy[k] * (px - X[a]);
          }
          double* zrow = zbuf.data() + static_cast<size_t>((y - row0) * W);
          int32_t* frow = fid.data() + static_cast<size_t>((y - row0) * W);
          for (int x = x0; x <= x1; ++x) {
            // Inside edge k: E > 0, or E == 0 where the tie rule includes it, i.e. E − excl >= 0.
            if (((E[0] - excl[0]) | (E[1] - excl[1]) | (E[2] - excl[2])) >= 0) {
              const double z = (static_cast<double>(E[0]) * s.zn[0] + static_cast<double>(E[1]) * s.zn[1] +
                                static_cast<double>(E[2]) * s.zn[2]) *
                               inv_area;
              if (z >= -1.0 && z <= 1.0 && z < zrow[x]) {
                zrow[x] = z;
                frow[x] = j;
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
          const int32_t j = fid[static_cast<size_t>((y - row0) * W + x)];
          if (j < 0) {
            out[0] = out[1] = out[2] = out[3] = scalar_t(0);
            continue;
          }
          const double pxn = (x + 0.5) / W * 2.0 - 1.0;
          double X[3], Y[3], Wc[3], Z[3];
          for (int i = 0; i < 3; ++i) {
            const scalar_t* c = cv + int64_t{list[j]->v[i]} * 4;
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
          out[3] = static_cast<scalar_t>(list[j]->f + 1);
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
