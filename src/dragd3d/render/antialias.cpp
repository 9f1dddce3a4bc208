#include "dragd3d/render/antialias.h"

#include <ATen/ATen.h>
#include <ATen/Parallel.h>
#include <torch/csrc/autograd/custom_function.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <unordered_map>
#include <vector>

#include "dragd3d/render/op_checks.h"
#include "dragd3d/render/tensor_backend.h"

namespace dragd3d {

namespace {

using torch::autograd::AutogradContext;
using torch::autograd::variable_list;

struct Event {
  int64_t a, o;  // flat pixel indices (b·H·W + y·W + x): front pixel, other pixel
  int64_t f;     // front face
  int64_t k;     // crossing edge of f (opposite corner k)
  double t;      // crossing position from a's centre, in [0, 1]
};

struct Screen {
  double x, y;
  bool ok;
};

struct Point {
  double x, y;
};

template <typename scalar_t>
inline Screen to_screen(const scalar_t* c, int H, int W) {
  const double w = c[3];
  if (!(w > 0)) return {0, 0, false};
  return {(c[0] / w + 1.0) * 0.5 * W, (c[1] / w + 1.0) * 0.5 * H, true};
}

// Edge function of edge i→j at p (unsigned: its sign is the side).
template <typename P>
inline double edge_fn(const P& i, const P& j, double px, double py) {
  return (j.x - i.x) * (py - i.y) - (j.y - i.y) * (px - i.x);
}

// Marks in `marks` (H·W bytes, one view) the pixel pairs the screen-space edge p–q crosses: bit
// 0 for the pair (x, y)–(x+1, y), which edges closer to vertical are blended across, bit 1 for
// (x, y)–(x, y+1), the others'. A crossing within kMarkSlack pixels of a pixel centre or of the
// edge's ends also marks the pairs on the other side: the walk's arithmetic (and the
// rasteriser's, which decides which face a pixel shows) rounds differently.
constexpr double kMarkSlack = 0.01;

void mark_crossed_pairs(const Point& p, const Point& q, int H, int W, uint8_t* marks) {
  const bool more_vertical = std::abs(q.x - p.x) <= std::abs(q.y - p.y);
  // Along the edge's major axis u (y for a more vertical edge), across it v.
  const double pu = more_vertical ? p.y : p.x, qu = more_vertical ? q.y : q.x;
  const double pv = more_vertical ? p.x : p.y, qv = more_vertical ? q.x : q.y;
  const int nu = more_vertical ? H : W, nv = more_vertical ? W : H;
  const double lo = std::min(pu, qu), hi = std::max(pu, qu);
  // Pixel-centre lines u = i + ½ the edge spans, clipped to the image.
  const double first = std::max(0.0, std::ceil(lo - 0.5 - kMarkSlack));
  const double last = std::min(nu - 1.0, std::floor(hi - 0.5 + kMarkSlack));
  if (!(first <= last)) return;
  const double span = qu - pu;
  for (int i = static_cast<int>(first); i <= static_cast<int>(last); ++i) {
    const double cu = std::clamp(i + 0.5, lo, hi);
    const double v = span != 0 ? pv + (qv - pv) * ((cu - pu) / span) : pv;
    // The pairs (j, j+1) whose centres j + ½, j + 1½ bracket v.
    const double j_lo = std::max(0.0, std::ceil(v - 1.5 - kMarkSlack));
    const double j_hi = std::min(nv - 2.0, std::floor(v - 0.5 + kMarkSlack));
    for (double j = j_lo; j <= j_hi; ++j) {
      const int64_t jj = static_cast<int64_t>(j);
      if (more_vertical) marks[static_cast<int64_t>(i) * W + jj] |= 1;
      else marks[jj * W + i] |= 2;
    }
  }
}

// For each view, the pixel pairs a silhouette edge may cross (mark_crossed_pairs over the
// edges find_events' walk can leave a surface through), so that find_events walks only those
// pairs instead of every pair of different faces. An edge counts as a silhouette unless both
// its faces are in front of the camera and lie on opposite sides of it with a margin far above
// rounding, since the walk evaluates that fold test from either face. Edges with an end behind
// the camera (or not a number) are never crossed by the walk; a view with an infinite screen
// position is not culled at all. Returns per view whether its marks apply.
std::vector<char> silhouette_pairs(const std::vector<Screen>& screen, const at::Tensor& edges_t, int64_t B,
                                   int64_t NV, int H, int W, std::vector<uint8_t>& marks) {
  const int64_t* edges = edges_t.data_ptr<int64_t>();
  const int64_t E = edges_t.size(0);
  const int64_t HW = static_cast<int64_t>(H) * W;
  marks.assign(static_cast<size_t>(B * HW), 0);
  std::vector<char> culled(static_cast<size_t>(B), 1);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  at::parallel_for(0, B, 1, [&](int64_t b_begin, int64_t b_end) {
    std::vector<Point> pts(static_cast<size_t>(NV));  // NaN where the walk stops
    for (int64_t b = b_begin; b < b_end; ++b) {
      bool finite_view = true;
      double extent = 1.0;  // 1 + the largest |coordinate|: the scale of the fold test's rounding
      for (int64_t v = 0; v < NV; ++v) {
        const Screen& s = screen[static_cast<size_t>(b * NV + v)];
        pts[static_cast<size_t>(v)] = s.ok ? Point{s.x, s.y} : Point{nan, nan};
        finite_view = finite_view && !std::isinf(s.x) && !std::isinf(s.y);
        if (s.ok) extent = std::max({extent, 1.0 + std::abs(s.x), 1.0 + std::abs(s.y)});
      }
      const double tol = 1e-10 * extent * extent;
      if (!finite_view) {
        culled[static_cast<size_t>(b)] = 0;
        continue;
      }
      uint8_t* mk = marks.data() + b * HW;
      for (int64_t r = 0; r < E; ++r) {
        const int64_t* e = edges + 4 * r;
        const Point &si = pts[static_cast<size_t>(e[0])], &sj = pts[static_cast<size_t>(e[1])];
        if (std::isnan(si.x + si.y + sj.x + sj.y)) continue;
        if (e[3] >= 0) {
          const Point &sk = pts[static_cast<size_t>(e[2])], &sq = pts[static_cast<size_t>(e[3])];
          const double e1 = edge_fn(si, sj, sk.x, sk.y), e2 = edge_fn(si, sj, sq.x, sq.y);
          if ((e1 > tol && e2 < -tol) || (e1 < -tol && e2 > tol)) continue;  // the surface continues (NaN: no)
        }
        mark_crossed_pairs(si, sj, H, W, mk);
      }
    }
  });
  return culled;
}

template <typename scalar_t>
void find_events(const at::Tensor& rast_t, const at::Tensor& clip_t, const at::Tensor& tri_t, const at::Tensor& nb_t,
                 const at::Tensor& edges, bool cull, std::vector<Event>& events) {
  const int64_t B = rast_t.size(0), NV = clip_t.size(1);
  const int H = static_cast<int>(rast_t.size(1)), W = static_cast<int>(rast_t.size(2));
  const scalar_t* rast = rast_t.data_ptr<scalar_t>();
  const scalar_t* clip = clip_t.data_ptr<scalar_t>();
  const int64_t* tri = tri_t.data_ptr<int64_t>();
  const int64_t* nb = nb_t.data_ptr<int64_t>();
  // Screen positions of every vertex of every view, computed once.
  std::vector<Screen> screen(static_cast<size_t>(B * NV));
  at::parallel_for(0, B * NV, 4096, [&](int64_t begin, int64_t end) {
    for (int64_t i = begin; i < end; ++i) screen[static_cast<size_t>(i)] = to_screen(clip + i * 4, H, W);
  });
  std::vector<uint8_t> marks;
  std::vector<char> culled(static_cast<size_t>(B), 0);
  if (cull) culled = silhouette_pairs(screen, edges, B, NV, H, W, marks);
  std::vector<std::vector<Event>> rows(static_cast<size_t>(B * H));
  at::parallel_for(0, B * H, 16, [&](int64_t begin, int64_t end) {
    for (int64_t row = begin; row < end; ++row) {
      const int64_t b = row / H;
      const int y = static_cast<int>(row % H);
      const Screen* sv = screen.data() + b * NV;
      const uint8_t* mk = culled[static_cast<size_t>(b)] ? marks.data() + (b * H + y) * W : nullptr;
      auto& out = rows[static_cast<size_t>(row)];
      for (int x = 0; x < W; ++x) {
        if (mk) {  // skip what no silhouette edge crosses, eight pixels at a time where possible
          uint64_t word = 1;
          if ((x & 7) == 0 && x + 8 <= W) std::memcpy(&word, mk + x, sizeof word);
          if (word == 0) {
            x += 7;
            continue;
          }
          if (mk[x] == 0) continue;
        }
        for (int dir = 0; dir < 2; ++dir) {
          const int x1 = dir == 0 ? x + 1 : x, y1 = dir == 0 ? y : y + 1;
          if (x1 >= W || y1 >= H) continue;
          if (mk && !(mk[x] & (1 << dir))) continue;
          const int64_t p0 = (b * H + y) * W + x, p1 = (b * H + y1) * W + x1;
          const int64_t f0 = static_cast<int64_t>(rast[p0 * 4 + 3]) - 1;
          const int64_t f1 = static_cast<int64_t>(rast[p1 * 4 + 3]) - 1;
          if (f0 == f1) continue;
          bool first_front;
          if (f0 < 0) first_front = false;
          else if (f1 < 0) first_front = true;
          else first_front = rast[p0 * 4 + 2] <= rast[p1 * 4 + 2];
          const int64_t pa = first_front ? p0 : p1, po = first_front ? p1 : p0;
          const int64_t f = first_front ? f0 : f1;
          const double ax = (first_front ? x : x1) + 0.5, ay = (first_front ? y : y1) + 0.5;
          const double ox = (first_front ? x1 : x) + 0.5, oy = (first_front ? y1 : y) + 0.5;
          // Follow the segment a→o across the surface at a: through edges where the surface
          // continues (to the neighbour face) until it leaves through a silhouette edge.
          int64_t cur = f;
          double t_exit = -1;
          int exit_k = -1;
          for (int step = 0; step < 8 && cur >= 0; ++step) {
            Screen s[3];
            bool ok = true;
            for (int i = 0; i < 3; ++i) {
              s[i] = sv[tri[3 * cur + i]];
              ok = ok && s[i].ok;
            }
            if (!ok) break;
            const double area = edge_fn(s[0], s[1], s[2].x, s[2].y);
            if (area == 0) break;
            const double sigma = area > 0 ? 1.0 : -1.0;
            int best_k = -1;
            double best_t = 1.0;
            for (int k = 0; k < 3; ++k) {
              const Screen& si = s[(k + 1) % 3];
              const Screen& sj = s[(k + 2) % 3];
              const double ea = sigma * edge_fn(si, sj, ax, ay);
              const double eo = sigma * edge_fn(si, sj, ox, oy);
              if (!(eo < ea) || !(eo < 0)) continue;  // the segment does not leave through this edge
              const double t = std::max(0.0, ea) / (std::max(0.0, ea) - eo);
              if (t < best_t) {
                best_t = t;
                best_k = k;
              }
            }
            if (best_k < 0) break;  // o lies on this face: no silhouette between a and o
            const int64_t g = nb[3 * cur + best_k];
            bool continues = false;
            if (g >= 0) {
              const int64_t vi = tri[3 * cur + (best_k + 1) % 3], vj = tri[3 * cur + (best_k + 2) % 3];
              int64_t vg = -1;
              for (int i = 0; i < 3; ++i)
                if (tri[3 * g + i] != vi && tri[3 * g + i] != vj) vg = tri[3 * g + i];
              const Screen q = vg >= 0 ? sv[vg] : Screen{0, 0, false};
              if (q.ok) {
                const Screen& si = s[(best_k + 1) % 3];
                const Screen& sj = s[(best_k + 2) % 3];
                continues = edge_fn(si, sj, s[best_k].x, s[best_k].y) * edge_fn(si, sj, q.x, q.y) < 0;
              }
            }
            if (!continues) {
              // Each silhouette edge is handled in one direction only: horizontal pixel pairs for
              // edges closer to vertical, vertical pairs for edges closer to horizontal (as in the
              // paper); otherwise a diagonal edge would be blended twice.
              const Screen& si = s[(best_k + 1) % 3];
              const Screen& sj = s[(best_k + 2) % 3];
              const bool more_vertical = std::abs(sj.x - si.x) <= std::abs(sj.y - si.y);
              if (more_vertical == (dir == 0)) {
                t_exit = best_t;
                exit_k = best_k;
              }
              break;
            }
            if (g == (first_front ? f1 : f0)) break;  // the other pixel shows the continuation
            cur = g;
          }
          if (exit_k < 0) continue;
          out.push_back({pa, po, cur, exit_k, std::min(1.0, t_exit)});
        }
      }
    }
  });
  size_t total = 0;
  for (const auto& r : rows) total += r.size();
  events.reserve(total);
  for (const auto& r : rows) events.insert(events.end(), r.begin(), r.end());
}

class AntialiasFunction : public torch::autograd::Function<AntialiasFunction> {
 public:
  static at::Tensor forward(AutogradContext* ctx, const at::Tensor& color, const at::Tensor& rast,
                            const at::Tensor& clip, const at::Tensor& tri, const at::Tensor& nb,
                            const at::Tensor& edges, bool cull) {
    at::Tensor out = color.clone();
    const int64_t C = color.size(3);
    std::vector<Event> events;
    AT_DISPATCH_FLOATING_TYPES(color.scalar_type(), "antialias", [&] {
      find_events<scalar_t>(rast, clip, tri, nb, edges, cull, events);
      const scalar_t* c = color.data_ptr<scalar_t>();
      scalar_t* o = out.data_ptr<scalar_t>();
      for (const Event& e : events) {
        if (e.t > 0.5) {
          const double alpha = e.t - 0.5;
          for (int64_t ch = 0; ch < C; ++ch)
            o[e.o * C + ch] += static_cast<scalar_t>(alpha * (c[e.a * C + ch] - c[e.o * C + ch]));
        } else {
          const double beta = 0.5 - e.t;
          for (int64_t ch = 0; ch < C; ++ch)
            o[e.a * C + ch] += static_cast<scalar_t>(beta * (c[e.o * C + ch] - c[e.a * C + ch]));
        }
      }
    });
    at::Tensor ev = at::empty({static_cast<int64_t>(events.size()), 4}, at::kLong);
    at::Tensor et = at::empty({static_cast<int64_t>(events.size())}, at::kDouble);
    int64_t* evp = ev.data_ptr<int64_t>();
    double* etp = et.data_ptr<double>();
    for (size_t i = 0; i < events.size(); ++i) {
      evp[4 * i] = events[i].a;
      evp[4 * i + 1] = events[i].o;
      evp[4 * i + 2] = events[i].f;
      evp[4 * i + 3] = events[i].k;
      etp[i] = events[i].t;
    }
    ctx->save_for_backward({color, rast, clip, tri, ev, et});
    return out;
  }

  static variable_list backward(AutogradContext* ctx, variable_list grad_outputs) {
    const auto s = ctx->get_saved_variables();
    const at::Tensor &color = s[0], &rast = s[1], &clip = s[2], &tri_t = s[3], &ev = s[4], &et = s[5];
    const at::Tensor grad = grad_outputs[0].contiguous();
    at::Tensor gcolor = grad.clone();
    at::Tensor gclip = at::zeros_like(clip);
    const int64_t C = color.size(3), NV = clip.size(1);
    const int H = static_cast<int>(rast.size(1)), W = static_cast<int>(rast.size(2));
    const int64_t HW = static_cast<int64_t>(H) * W;
    AT_DISPATCH_FLOATING_TYPES(color.scalar_type(), "antialias_backward", [&] {
      const scalar_t* c = color.data_ptr<scalar_t>();
      const scalar_t* g = grad.data_ptr<scalar_t>();
      const scalar_t* cl = clip.data_ptr<scalar_t>();
      const int64_t* tri = tri_t.data_ptr<int64_t>();
      scalar_t* gc = gcolor.data_ptr<scalar_t>();
      scalar_t* gcl = gclip.data_ptr<scalar_t>();
      const int64_t* evp = ev.data_ptr<int64_t>();
      const double* etp = et.data_ptr<double>();
      for (int64_t i = 0; i < ev.size(0); ++i) {
        const int64_t a = evp[4 * i], o = evp[4 * i + 1], f = evp[4 * i + 2], k = evp[4 * i + 3];
        const double t = etp[i];
        double gt = 0;
        if (t > 0.5) {
          const double alpha = t - 0.5;
          for (int64_t ch = 0; ch < C; ++ch) {
            const double go = g[o * C + ch];
            gc[a * C + ch] += static_cast<scalar_t>(alpha * go);
            gc[o * C + ch] -= static_cast<scalar_t>(alpha * go);
            gt += go * (c[a * C + ch] - c[o * C + ch]);
          }
        } else {
          const double beta = 0.5 - t;
          for (int64_t ch = 0; ch < C; ++ch) {
            const double ga = g[a * C + ch];
            gc[o * C + ch] += static_cast<scalar_t>(beta * ga);
            gc[a * C + ch] -= static_cast<scalar_t>(beta * ga);
            gt -= ga * (c[o * C + ch] - c[a * C + ch]);
          }
        }
        if (gt == 0 || t >= 1.0) continue;
        // t = Ea / (Ea − Eo) with E the edge function of edge i→j at the two pixel centres.
        const int64_t b = a / HW;
        const double ax = (a % HW) % W + 0.5, ay = static_cast<double>((a % HW) / W) + 0.5;
        const double ox = (o % HW) % W + 0.5, oy = static_cast<double>((o % HW) / W) + 0.5;
        const int64_t vi = tri[3 * f + (k + 1) % 3], vj = tri[3 * f + (k + 2) % 3];
        const scalar_t* ci = cl + (b * NV + vi) * 4;
        const scalar_t* cj = cl + (b * NV + vj) * 4;
        const Screen si = to_screen(ci, H, W), sj = to_screen(cj, H, W);
        const double Ea = edge_fn(si, sj, ax, ay), Eo = edge_fn(si, sj, ox, oy);
        const double den = Ea - Eo;
        if (den == 0) continue;
        const double dEa = gt * (-Eo) / (den * den), dEo = gt * Ea / (den * den);
        // dE/d(six, siy, sjx, sjy) at p: (sjy − py, px − sjx, py − siy, −(px − six)).
        const double gsix = dEa * (sj.y - ay) + dEo * (sj.y - oy);
        const double gsiy = dEa * (ax - sj.x) + dEo * (ox - sj.x);
        const double gsjx = dEa * (ay - si.y) + dEo * (oy - si.y);
        const double gsjy = -dEa * (ax - si.x) - dEo * (ox - si.x);
        auto to_clip = [&](const scalar_t* cc, double gsx, double gsy, scalar_t* out) {
          const double w = cc[3];
          const double kx = 0.5 * W / w, ky = 0.5 * H / w;
          out[0] += static_cast<scalar_t>(gsx * kx);
          out[1] += static_cast<scalar_t>(gsy * ky);
          out[3] += static_cast<scalar_t>(-(gsx * kx * cc[0] + gsy * ky * cc[1]) / w);
        };
        to_clip(ci, gsix, gsiy, gcl + (b * NV + vi) * 4);
        to_clip(cj, gsjx, gsjy, gcl + (b * NV + vj) * 4);
      }
    });
    return {gcolor, at::Tensor(), gclip, at::Tensor(), at::Tensor(), at::Tensor(), at::Tensor()};
  }
};

}  // namespace

at::Tensor edge_neighbors(const at::Tensor& tri) {
  detail::check_shape("edge_neighbors", "tri", tri, {-1, 3}, "[F, 3]");
  const at::Tensor t = tri.to(at::kCPU, at::kLong).contiguous();
  const int64_t F = t.size(0);
  const int64_t* p = t.data_ptr<int64_t>();
  at::Tensor out = at::full({F, 3}, -1, at::kLong);
  int64_t* o = out.data_ptr<int64_t>();
  struct Slot {
    int64_t face = -1, k = -1;
    int count = 0;
  };
  std::unordered_map<uint64_t, Slot> edges;
  edges.reserve(static_cast<size_t>(F * 2));
  auto key = [](int64_t a, int64_t b) {
    if (a > b) std::swap(a, b);
    return (static_cast<uint64_t>(a) << 32) ^ static_cast<uint64_t>(b);
  };
  for (int64_t f = 0; f < F; ++f)
    for (int k = 0; k < 3; ++k) {
      Slot& s = edges[key(p[3 * f + (k + 1) % 3], p[3 * f + (k + 2) % 3])];
      ++s.count;
      if (s.count == 1) {
        s.face = f;
        s.k = k;
      } else if (s.count == 2) {
        o[3 * f + k] = s.face;
        o[3 * s.face + s.k] = f;
      } else if (s.count == 3) {  // non-manifold: every face of the edge sees a boundary
        o[3 * f + k] = -1;
        const int64_t g = o[3 * s.face + s.k];
        o[3 * s.face + s.k] = -1;
        if (g >= 0)
          for (int kk = 0; kk < 3; ++kk)
            if (o[3 * g + kk] == s.face) o[3 * g + kk] = -1;
      }
    }
  return out;
}

at::Tensor edge_records(const at::Tensor& tri, const at::Tensor& neighbors) {
  detail::check_shape("edge_records", "tri", tri, {-1, 3}, "[F, 3]");
  detail::check_shape("edge_records", "neighbors", neighbors, {tri.size(0), 3}, "[F, 3]");
  const at::Tensor t = tri.to(at::kCPU, at::kLong).contiguous(), n = neighbors.to(at::kCPU, at::kLong).contiguous();
  const int64_t* p = t.data_ptr<int64_t>();
  const int64_t* nb = n.data_ptr<int64_t>();
  const int64_t F = t.size(0);
  std::vector<int64_t> rows;
  rows.reserve(static_cast<size_t>(8 * F));
  for (int64_t f = 0; f < F; ++f)
    for (int k = 0; k < 3; ++k) {
      const int64_t g = nb[3 * f + k];
      DRAGD3D_CHECK(g >= -1 && g < F, "edge_records: neighbors[{}][{}] = {} is not a face index or -1", f, k, g);
      if (g >= 0 && g < f && (nb[3 * g] == f || nb[3 * g + 1] == f || nb[3 * g + 2] == f))
        continue;  // an interior edge is recorded from its lower face
      const int64_t i = p[3 * f + (k + 1) % 3], j = p[3 * f + (k + 2) % 3];
      int64_t q = -1;
      if (g >= 0)
        for (int m = 0; m < 3; ++m)
          if (p[3 * g + m] != i && p[3 * g + m] != j) q = p[3 * g + m];
      rows.insert(rows.end(), {i, j, p[3 * f + k], q});
    }
  const int64_t E = static_cast<int64_t>(rows.size() / 4);
  at::Tensor out = at::empty({E, 4}, at::kLong);
  std::copy(rows.begin(), rows.end(), out.data_ptr<int64_t>());
  return out;
}

namespace {

at::Tensor antialias_impl(const at::Tensor& color, const at::Tensor& rast, const at::Tensor& clip, const at::Tensor& tri,
                          const at::Tensor& neighbors, const at::Tensor& edges, bool cull, RenderBackend backend) {
  detail::check_shape("antialias", "rast", rast, {-1, -1, -1, 4}, "[B, H, W, 4]");
  detail::check_floating("antialias", "rast", rast);
  detail::check_shape("antialias", "color", color, {rast.size(0), rast.size(1), rast.size(2), -1}, "[B, H, W, C]");
  detail::check_shape("antialias", "clip", clip, {rast.size(0), -1, 4}, "[B, V, 4]");
  detail::check_shape("antialias", "tri", tri, {-1, 3}, "[F, 3]");
  detail::check_shape("antialias", "neighbors", neighbors, {tri.size(0), 3}, "[F, 3]");
  detail::check_same("antialias", "color", color, rast, "rast");
  detail::check_same("antialias", "clip", clip, rast, "rast");
  if (detail::use_tensor_backend(backend, rast.device().is_cpu(), "antialias", rast.device().str())) {
    const at::Tensor tri64 = tri.to(rast.device(), at::kLong).contiguous();
    const at::Tensor nb64 = neighbors.to(rast.device(), at::kLong).contiguous();
    if (tri64.numel() > 0) {  // the walk indexes screen positions and faces by these
      const int64_t lo = tri64.min().item<int64_t>(), hi = tri64.max().item<int64_t>();
      DRAGD3D_CHECK(lo >= 0 && hi < clip.size(1), "antialias: tri indexes vertex {} but clip has {} vertices",
                    lo < 0 ? lo : hi, clip.size(1));
      const int64_t nlo = nb64.min().item<int64_t>(), nhi = nb64.max().item<int64_t>();
      DRAGD3D_CHECK(nlo >= -1 && nhi < tri.size(0), "antialias: neighbors holds {}, not a face index or -1",
                    nlo < -1 ? nlo : nhi);
    }
    return detail::antialias_tensor(color.contiguous(), rast.detach().contiguous(), clip.contiguous(), tri64, nb64);
  }
  detail::check_shape("antialias", "edges", edges, {-1, 4}, "[E, 4]");
  if (edges.numel() > 0) {  // the culling indexes screen positions by these
    const at::Tensor e = edges.to(at::kLong);
    const int64_t lo = e.slice(1, 0, 3).min().item<int64_t>(), lo_q = e.select(1, 3).min().item<int64_t>();
    const int64_t hi = e.max().item<int64_t>();
    DRAGD3D_CHECK(lo >= 0 && lo_q >= -1 && hi < clip.size(1),
                  "antialias: edges index vertex {} but clip has {} vertices (expected edge_records(tri, neighbors))",
                  lo < 0 ? lo : (lo_q < -1 ? lo_q : hi), clip.size(1));
  }
  return AntialiasFunction::apply(color.contiguous(), rast.detach().contiguous(), clip.contiguous(),
                                  tri.to(at::kLong).contiguous(), neighbors.to(at::kLong).contiguous(),
                                  edges.to(at::kCPU, at::kLong).contiguous(), cull);
}

}  // namespace

at::Tensor antialias(const at::Tensor& color, const at::Tensor& rast, const at::Tensor& clip, const at::Tensor& tri,
                     const at::Tensor& neighbors, const at::Tensor& edges, RenderBackend backend) {
  if (detail::use_tensor_backend(backend, rast.defined() && rast.device().is_cpu(), "antialias",
                                 rast.defined() ? rast.device().str() : "undefined"))
    return antialias_impl(color, rast, clip, tri, neighbors, at::Tensor(), true, RenderBackend::Tensor);
  return antialias_impl(color, rast, clip, tri, neighbors, edges.defined() ? edges : edge_records(tri, neighbors), true,
                        RenderBackend::Cpu);
}

namespace detail {

at::Tensor antialias_every_pair(const at::Tensor& color, const at::Tensor& rast, const at::Tensor& clip,
                                const at::Tensor& tri, const at::Tensor& neighbors) {
  return antialias_impl(color, rast, clip, tri, neighbors, at::empty({0, 4}, at::kLong), false, RenderBackend::Cpu);
}

}  // namespace detail

}  // namespace dragd3d
