// The tensor backend of antialias() (antialias.h describes the method): the CPU kernel's events
// found with tensor operations over pixel pairs, in the same float64 arithmetic, and the blend
// written so that autograd gives the CPU kernel's gradients.
//
//   1. Every horizontally / vertically adjacent pixel pair showing two different faces is a
//      candidate; the front one (smaller depth, any face before the background) is `a`.
//   2. The walk from a's face along the segment a→o, at most 8 faces, all candidates at once:
//      each step finds the edge the segment leaves the face through (smallest crossing t < 1),
//      stops on a silhouette edge (no neighbour, or the neighbour folds away) — an event when the
//      edge's direction matches the pair's — or where o's face continues the surface, and goes on
//      to the neighbour otherwise. Finished candidates drop out after each step.
//   3. The blend: the pixel on the far side of the crossing takes |t − ½| of the other's colour,
//      summed over events with index_add. The crossing's value is the walk's t; its gradient is
//      that of t = Ea / (Ea − Eo) in the exit edge's screen positions (what the CPU backward
//      differentiates), so it flows to the clip-space positions of the edge's two vertices.
#include <ATen/ATen.h>

#include "dragd3d/render/tensor_backend.h"

namespace dragd3d::detail {

namespace {

// Edge function of edge i→j at p (its sign is the side), as antialias.cpp's edge_fn.
at::Tensor edge_fn(const at::Tensor& ix, const at::Tensor& iy, const at::Tensor& jx, const at::Tensor& jy,
                   const at::Tensor& px, const at::Tensor& py) {
  return (jx - ix) * (py - iy) - (jy - iy) * (px - ix);
}

// Screen positions of every vertex of every view, flat [B·V]: x, y (0 where not in front of the
// camera) and whether in front (w > 0).
struct ScreenPoints {
  at::Tensor x, y, ok;
  // The points of flat vertex indices `i` (any shape).
  at::Tensor gx(const at::Tensor& i) const { return x.index_select(0, i.reshape({-1})).reshape(i.sizes()); }
  at::Tensor gy(const at::Tensor& i) const { return y.index_select(0, i.reshape({-1})).reshape(i.sizes()); }
  at::Tensor gok(const at::Tensor& i) const { return ok.index_select(0, i.reshape({-1})).reshape(i.sizes()); }
};

ScreenPoints screen_points(const at::Tensor& clip, int64_t H, int64_t W) {
  const at::Tensor c = clip.to(at::kDouble).reshape({-1, 4});
  const at::Tensor w = c.select(1, 3);
  const at::Tensor ok = w > 0;  // false for NaN
  const at::Tensor ws = at::where(ok, w, at::ones_like(w));
  const at::Tensor zero = at::zeros({}, w.options());
  // ((x/w + 1)·½)·W, in the CPU kernel's order.
  return {at::where(ok, ((c.select(1, 0) / ws + 1.0) * 0.5) * static_cast<double>(W), zero),
          at::where(ok, ((c.select(1, 1) / ws + 1.0) * 0.5) * static_cast<double>(H), zero), ok};
}

// Column `k` ([N] int64 in 0..2) of rows `rows` [N, 3].
at::Tensor pick(const at::Tensor& rows, const at::Tensor& k) { return rows.gather(1, k.unsqueeze(1)).squeeze(1); }

}  // namespace

at::Tensor antialias_tensor(const at::Tensor& color, const at::Tensor& rast, const at::Tensor& clip,
                            const at::Tensor& tri, const at::Tensor& neighbors) {
  const int64_t B = rast.size(0), H = rast.size(1), W = rast.size(2), C = color.size(3), HW = H * W;
  const int64_t NV = clip.size(1);
  const at::Tensor colf = color.reshape({B * HW, C});
  if (tri.size(0) == 0 || B * HW < 2) return colf.reshape({B, H, W, C}) + 0;
  const auto lopt = tri.options();
  const at::Tensor nb = neighbors.reshape({-1});
  const ScreenPoints sd = screen_points(clip, H, W);  // with gradient, for the blend's t
  const ScreenPoints s{sd.x.detach(), sd.y.detach(), sd.ok};

  // 1. candidate pairs (p0, p1) of different faces; dir 0: (x, y)–(x+1, y), dir 1: (x, y)–(x, y+1)
  const at::Tensor fid = rast.select(3, 3).to(at::kLong) - 1;  // [B, H, W], −1 background
  const at::Tensor depth = rast.select(3, 2).reshape({-1});
  std::vector<at::Tensor> p0s, p1s, dirs;
  for (int dir = 0; dir < 2; ++dir) {
    const int64_t dy = dir, dx = 1 - dir;
    if (W - dx < 1 || H - dy < 1) continue;
    const at::Tensor a = fid.slice(1, 0, H - dy).slice(2, 0, W - dx), b = fid.slice(1, dy, H).slice(2, dx, W);
    const at::Tensor idx = at::nonzero(a != b);  // [N, 3] (view, y, x)
    const at::Tensor p0 = (idx.select(1, 0) * H + idx.select(1, 1)) * W + idx.select(1, 2);
    p0s.push_back(p0);
    p1s.push_back(p0 + (dir == 0 ? 1 : W));
    dirs.push_back(at::full({p0.size(0)}, dir, lopt));
  }
  const at::Tensor p0 = at::cat(p0s), p1 = at::cat(p1s), dir = at::cat(dirs);
  const at::Tensor fflat = fid.reshape({-1});
  const at::Tensor f0 = fflat.index_select(0, p0), f1 = fflat.index_select(0, p1);
  const at::Tensor first_front =
      at::where(f0 < 0, at::zeros_like(f0, at::kBool),
                at::where(f1 < 0, at::ones_like(f0, at::kBool), depth.index_select(0, p0) <= depth.index_select(0, p1)));
  const at::Tensor pa = at::where(first_front, p0, p1), po = at::where(first_front, p1, p0);
  const at::Tensor other = at::where(first_front, f1, f0);
  const at::Tensor view = pa.div(HW, "floor");
  auto centre = [&](const at::Tensor& p, bool y) {
    const at::Tensor q = at::remainder(p, HW);
    return (y ? q.div(W, "floor") : at::remainder(q, W)).to(at::kDouble) + 0.5;
  };
  const at::Tensor ax = centre(pa, false), ay = centre(pa, true), ox = centre(po, false), oy = centre(po, true);
  const at::Tensor base = view * NV;  // flat screen index of the view's vertex 0

  // 2. the walk
  const int64_t N = p0.size(0);
  at::Tensor cur = at::where(first_front, f0, f1);
  at::Tensor t_exit = at::full({N}, -1.0, ax.options());
  at::Tensor k_exit = at::full({N}, -1, lopt), f_exit = at::full({N}, -1, lopt);
  at::Tensor act = at::arange(N, lopt);
  for (int step = 0; step < 8 && act.numel() > 0; ++step) {
    const at::Tensor c = cur.index_select(0, act), bo = base.index_select(0, act);
    const at::Tensor axs = ax.index_select(0, act), ays = ay.index_select(0, act);
    const at::Tensor oxs = ox.index_select(0, act), oys = oy.index_select(0, act);
    const at::Tensor corners = tri.index_select(0, c);  // [Na, 3]
    const at::Tensor g3 = corners + bo.unsqueeze(1);
    const at::Tensor sx = s.gx(g3), sy = s.gy(g3);
    const at::Tensor all_ok = s.gok(g3).all(1);
    auto X = [&](int i) { return sx.select(1, i); };
    auto Y = [&](int i) { return sy.select(1, i); };
    const at::Tensor area = edge_fn(X(0), Y(0), X(1), Y(1), X(2), Y(2));
    const at::Tensor sigma = at::where(area > 0, at::ones_like(area), -at::ones_like(area));
    at::Tensor best_t = at::ones_like(area), best_k = at::full({c.size(0)}, -1, lopt);
    for (int k = 0; k < 3; ++k) {
      const int i = (k + 1) % 3, j = (k + 2) % 3;
      const at::Tensor ea = sigma * edge_fn(X(i), Y(i), X(j), Y(j), axs, ays);
      const at::Tensor eo = sigma * edge_fn(X(i), Y(i), X(j), Y(j), oxs, oys);
      const at::Tensor eap = at::where(ea > 0, ea, at::zeros_like(ea));  // std::max(0, ea), NaN → 0
      const at::Tensor t = eap / (eap - eo);
      const at::Tensor better = (eo < ea) & (eo < 0) & (t < best_t);
      best_t = at::where(better, t, best_t);
      best_k = at::where(better, at::full_like(best_k, k), best_k);
    }
    const at::Tensor found = all_ok & (area != 0) & (best_k >= 0);
    const at::Tensor ks = best_k.clamp_min(0);
    const at::Tensor vi = pick(corners, at::remainder(ks + 1, 3)), vj = pick(corners, at::remainder(ks + 2, 3));
    const at::Tensor vk = pick(corners, ks);
    const at::Tensor six = s.gx(vi + bo), siy = s.gy(vi + bo), sjx = s.gx(vj + bo), sjy = s.gy(vj + bo);
    // The neighbour across the exit edge, its third vertex, and whether the surface folds away.
    const at::Tensor g = nb.index_select(0, c * 3 + ks);
    const at::Tensor tg = tri.index_select(0, g.clamp_min(0));
    at::Tensor vg = at::full_like(g, -1);
    for (int i = 0; i < 3; ++i) {
      const at::Tensor q = tg.select(1, i);
      vg = at::where((q != vi) & (q != vj), q, vg);
    }
    const at::Tensor q_at = vg.clamp_min(0) + bo;
    const at::Tensor q_ok = (g >= 0) & (vg >= 0) & s.gok(q_at);
    const at::Tensor fold = edge_fn(six, siy, sjx, sjy, s.gx(vk + bo), s.gy(vk + bo)) *
                            edge_fn(six, siy, sjx, sjy, s.gx(q_at), s.gy(q_at));
    const at::Tensor continues = q_ok & (fold < 0);
    // Each silhouette edge blends across one kind of pair only (antialias.cpp).
    const at::Tensor more_vertical = (sjx - six).abs() <= (sjy - siy).abs();
    const at::Tensor exits = found & ~continues & (more_vertical == (dir.index_select(0, act) == 0));
    const at::Tensor e = act.masked_select(exits);
    t_exit.index_put_({e}, best_t.masked_select(exits));
    k_exit.index_put_({e}, best_k.masked_select(exits));
    f_exit.index_put_({e}, c.masked_select(exits));
    const at::Tensor go_on = found & continues & (g != other.index_select(0, act));
    cur.index_put_({act.masked_select(go_on)}, g.masked_select(go_on));
    act = act.masked_select(go_on);
  }

  // 3. the blend
  const at::Tensor ev = at::nonzero(k_exit >= 0).squeeze(1);
  const at::Tensor t = t_exit.index_select(0, ev).clamp_max(1.0);
  const at::Tensor ea_ = pa.index_select(0, ev), eo_ = po.index_select(0, ev);
  const at::Tensor corners = tri.index_select(0, f_exit.index_select(0, ev));
  const at::Tensor ke = k_exit.index_select(0, ev), be = base.index_select(0, ev);
  const at::Tensor vi = pick(corners, at::remainder(ke + 1, 3)) + be, vj = pick(corners, at::remainder(ke + 2, 3)) + be;
  const at::Tensor eax = ax.index_select(0, ev), eay = ay.index_select(0, ev), eox = ox.index_select(0, ev),
                   eoy = oy.index_select(0, ev);
  const at::Tensor six = sd.gx(vi), siy = sd.gy(vi), sjx = sd.gx(vj), sjy = sd.gy(vj);
  const at::Tensor Ea = edge_fn(six, siy, sjx, sjy, eax, eay), Eo = edge_fn(six, siy, sjx, sjy, eox, eoy);
  const at::Tensor den = Ea - Eo;
  const at::Tensor differentiable = (t < 1.0) & (den.detach() != 0);
  const at::Tensor t_fd = at::where(differentiable, Ea / at::where(differentiable, den, at::ones_like(den)),
                                    at::zeros_like(den));
  const at::Tensor tt = t + (t_fd - t_fd.detach());  // the walk's value, the gradient of Ea / (Ea − Eo)
  const at::Tensor far = t > 0.5;
  const at::Tensor target = at::where(far, eo_, ea_), source = at::where(far, ea_, eo_);
  const at::Tensor weight = at::where(far, tt - 0.5, 0.5 - tt).unsqueeze(1);
  const at::Tensor diff = colf.index_select(0, source) - colf.index_select(0, target);
  const at::Tensor blend = (weight * diff.to(at::kDouble)).to(color.scalar_type());
  return colf.index_add(0, target, blend).reshape({B, H, W, C});
}

}  // namespace dragd3d::detail
