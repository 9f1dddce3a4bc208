// The tensor backend of interpolate(), texture_sample(), vertex_normals(), shade() and
// linear_to_srgb() (antialias() in antialias_tensor.cpp). Every pixel is computed, background
// included, and masked with where(): no compaction, so nothing waits for the device but the
// callers' argument checks.
#include "dragd3d/render/tensor_backend.h"

#include <ATen/ATen.h>
#include <ATen/core/grad_mode.h>

namespace dragd3d::detail {

namespace {

constexpr double kOneOverPi = 0.31830988618379067154;

// Each pixel's face (0 on the background, so that gathers stay in range) and whether it is covered.
struct PixelFaces {
  at::Tensor face;     // [P] int64
  at::Tensor covered;  // [P] bool
};

PixelFaces pixel_faces(const at::Tensor& rast) {
  const at::Tensor id = rast.detach().select(3, 3).reshape({-1});
  return {(id.to(at::kLong) - 1).clamp_min(0), id != 0};
}

// Where a safe denominator is needed: x where `keep`, else 1 (so neither branch of a where() nor
// its gradient is inf or NaN).
at::Tensor safe(const at::Tensor& x, const at::Tensor& keep) { return at::where(keep, x, at::ones_like(x)); }

// index_select(0, index) whose backward, a scatter (index_add), sums in float64 as the CPU
// kernels' accumulators do: float32 sums over a vertex's thousands of pixels would keep ~1e-6.
// The values gathered are the same.
at::Tensor gather_rows(const at::Tensor& src, const at::Tensor& index) {
  if (at::GradMode::is_enabled() && src.requires_grad() && src.scalar_type() != at::kDouble)
    return src.to(at::kDouble).index_select(0, index).to(src.scalar_type());
  return src.index_select(0, index);
}

}  // namespace

at::Tensor interpolate_tensor(const at::Tensor& attr, const at::Tensor& rast, const at::Tensor& tri) {
  const int64_t B = rast.size(0), H = rast.size(1), W = rast.size(2), P = B * H * W;
  const int64_t Ba = attr.size(0), n = attr.size(1), C = attr.size(2);
  if (tri.size(0) == 0) return (attr.sum() * 0).expand({B, H, W, C});  // all background, still in the graph
  const PixelFaces pf = pixel_faces(rast);
  at::Tensor corners = tri.index_select(0, pf.face);  // [P, 3]
  if (Ba > 1) {
    const at::Tensor view = at::arange(P, corners.options()).div(H * W, "floor");
    corners = corners + (view * n).unsqueeze(1);
  }
  const at::Tensor a = gather_rows(attr.reshape({Ba * n, C}), corners.reshape({-1})).reshape({P, 3, C});
  const at::Tensor r = rast.reshape({P, 4});
  const at::Tensor u = r.select(1, 0).unsqueeze(1), v = r.select(1, 1).unsqueeze(1);
  const at::Tensor w = 1 - u - v;  // the CPU kernel's order of operations
  const at::Tensor out = w * a.select(1, 0) + u * a.select(1, 1) + v * a.select(1, 2);  // [P, C]
  return at::where(pf.covered.unsqueeze(1), out, at::zeros({}, out.options())).reshape({B, H, W, C});
}

at::Tensor texture_sample_tensor(const at::Tensor& texels, const at::Tensor& layout, const at::Tensor& layer,
                                 const at::Tensor& uv, bool repeat) {
  const auto dev = texels.device();
  const int64_t C = texels.size(1), P = uv.numel() / 2;
  const at::Tensor l = layer.reshape({-1}).to(dev);
  // Taps and weights in float64, as the CPU kernel takes them: at 2k texels a float32 u·Wt keeps
  // only ~1e-4 of the fraction between two texels.
  const at::Tensor uvd = uv.reshape({P, 2}).to(at::kDouble);
  at::Tensor u = uvd.select(1, 0), v = uvd.select(1, 1);
  const at::Tensor valid = (l >= 0) & (u.abs() < 1e9) & (v.abs() < 1e9);  // false for NaN and ±inf
  u = at::where(valid, u, at::zeros({}, u.options()));
  v = at::where(valid, v, at::zeros({}, v.options()));
  const at::Tensor lay = layout.to(dev).index_select(0, l.clamp_min(0));  // [P, 3] (Ht, Wt, offset)
  const at::Tensor Ht = lay.select(1, 0), Wt = lay.select(1, 1), offset = lay.select(1, 2);
  const at::Tensor x = u * Wt.to(at::kDouble) - 0.5, y = (1.0 - v) * Ht.to(at::kDouble) - 0.5;
  const at::Tensor xf = x.detach().floor(), yf = y.detach().floor();
  const at::Tensor fx = x - xf, fy = y - yf;
  const at::Tensor j = xf.to(at::kLong), i = yf.to(at::kLong);
  auto wrap = [&](const at::Tensor& k, const at::Tensor& size) {
    return repeat ? at::remainder(k, size) : at::minimum(at::maximum(k, at::zeros_like(k)), size - 1);
  };
  const at::Tensor j0 = wrap(j, Wt), j1 = wrap(j + 1, Wt), i0 = wrap(i, Ht), i1 = wrap(i + 1, Ht);
  const at::Tensor taps = at::stack({offset + i0 * Wt + j0, offset + i0 * Wt + j1, offset + i1 * Wt + j0,
                                     offset + i1 * Wt + j1}, 1);  // [P, 4]
  const at::Tensor t = gather_rows(texels, taps.reshape({-1})).reshape({P, 4, C}).to(at::kDouble);
  const at::Tensor gx = 1 - fx, gy = 1 - fy;
  const at::Tensor w00 = (gx * gy).unsqueeze(1), w01 = (fx * gy).unsqueeze(1), w10 = (gx * fy).unsqueeze(1),
                   w11 = (fx * fy).unsqueeze(1);
  const at::Tensor o = w00 * t.select(1, 0) + w01 * t.select(1, 1) + w10 * t.select(1, 2) + w11 * t.select(1, 3);
  std::vector<int64_t> shape(uv.sizes().begin(), uv.sizes().end());
  shape.back() = C;
  return at::where(valid.unsqueeze(1), o, at::zeros({}, o.options())).to(texels.scalar_type()).reshape(shape);
}

at::Tensor vertex_normals_tensor(const at::Tensor& V, const at::Tensor& F) {
  const int64_t m = F.size(0);
  const at::Tensor Vd = V.to(at::kDouble);
  const at::Tensor v0 = Vd.index_select(0, F.select(1, 0)), v1 = Vd.index_select(0, F.select(1, 1)),
                   v2 = Vd.index_select(0, F.select(1, 2));
  const at::Tensor n = at::linalg_cross(v1 - v0, v2 - v0, 1);  // [m, 3], length 2·area
  // Corner by corner in face order, as the CPU kernel sums them.
  const at::Tensor sum =
      at::zeros_like(Vd).index_add(0, F.reshape({-1}), n.unsqueeze(1).expand({m, 3, 3}).reshape({3 * m, 3}));
  constexpr double kMinLength = 1e-20;  // normals.cpp: no direction below it, and no gradient
  const at::Tensor len2 = sum.square().sum(1, true);
  const at::Tensor big = len2.detach().sqrt() > kMinLength;
  const at::Tensor inv = 1.0 / safe(len2, big).sqrt();
  return at::where(big, sum * inv, sum.detach() * (1.0 / kMinLength)).to(V.scalar_type());
}

at::Tensor shade_tensor(const SurfaceAttributes& surface, const at::Tensor& tri, const at::Tensor& rast,
                        const at::Tensor& light, const ShadeParams& sp) {
  const int64_t B = rast.size(0), H = rast.size(1), W = rast.size(2), HW = H * W;
  const auto dev = rast.device();
  const PixelFaces pf = pixel_faces(rast);
  // Interpolated in the data's dtype (as the CPU kernel's lerp), shaded in float64.
  auto lerp = [&](const at::Tensor& a) { return interpolate_tensor(a.unsqueeze(0), rast, tri).reshape({B, HW, 3}); };
  auto per_face = [&](const at::Tensor& a) { return gather_rows(a, pf.face).reshape({B, HW, 3}); };
  const at::Tensor P = lerp(surface.positions).to(at::kDouble);
  const at::Tensor N = (surface.normals_per_face ? per_face(surface.normals) : lerp(surface.normals)).to(at::kDouble);
  at::Tensor A;
  switch (surface.albedo_source) {
    case AlbedoSource::Pixel: A = surface.albedo.reshape({B, HW, 3}); break;
    case AlbedoSource::Vertex: A = lerp(surface.albedo); break;
    case AlbedoSource::Face: A = per_face(surface.albedo); break;
  }
  const at::Tensor eye = light.to(dev, at::kDouble).unsqueeze(1);  // [B, 1, 3]
  const at::Tensor D = eye - P;
  // n̂ = N/|N| and l̂ = D/|D|, zero where the length is 0 (shade_pixel's 1/0 → 0).
  auto unit = [&](const at::Tensor& X) {
    const at::Tensor len2 = X.square().sum(2, true);
    const at::Tensor pos = len2.detach() > 0;
    return X * at::where(pos, 1.0 / safe(len2, pos).sqrt(), at::zeros({}, len2.options()));
  };
  const at::Tensor c = (unit(N) * unit(D)).sum(2, true);  // n̂·l̂, [B, HW, 1]
  const at::Tensor L = at::relu(sp.two_sided ? c.abs() : c);
  const at::Tensor k = sp.ambient + (sp.light_power * kOneOverPi) * L;
  const at::Tensor lit = A.to(at::kDouble) * k;
  const at::Tensor bg = at::tensor({sp.background[0], sp.background[1], sp.background[2]}, lit.options());
  return at::where(pf.covered.reshape({B, HW, 1}), lit, bg).to(rast.scalar_type()).reshape({B, H, W, 3});
}

at::Tensor linear_to_srgb_tensor(const at::Tensor& x) {
  constexpr double kKnee = 0.0031308;
  const at::Tensor linear = x * 12.92;
  // The power branch only sees x above the knee, so its gradient is finite where where() drops it.
  const at::Tensor curve = 1.055 * at::pow(x.clamp_min(kKnee), 1.0 / 2.4) - 0.055;
  const at::Tensor y = at::where(x <= kKnee, linear, curve);
  // Clamped to [0, 1] with no gradient at or beyond the ends, as the CPU kernel.
  return at::where(x <= 0, at::zeros({}, x.options()), at::where(x >= 1, at::ones({}, x.options()), y));
}

}  // namespace dragd3d::detail
