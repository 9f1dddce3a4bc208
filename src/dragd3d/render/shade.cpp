#include "dragd3d/render/shade.h"

#include <ATen/ATen.h>
#include <ATen/Parallel.h>
#include <torch/csrc/autograd/custom_function.h>

#include <cmath>
#include <vector>

#include "dragd3d/render/op_checks.h"
#include "dragd3d/render/tensor_backend.h"

namespace dragd3d {

namespace {

using torch::autograd::AutogradContext;
using torch::autograd::variable_list;
constexpr double kInvPi = 0.31830988618379067154;

struct PixelShade {
  double n[3], l[3];   // unit normal, unit light direction
  double inv_nl, inv_dl;  // 1/|normal|, 1/|eye − position|
  double c;            // n̂·l̂
  double k;            // ambient + power·L/π
  double dk_dc;        // dk/dc
};

template <typename scalar_t>
inline PixelShade shade_pixel(const scalar_t* nrm, const scalar_t* pos, const double* eye, const ShadeParams& sp) {
  PixelShade s{};
  const double nl = std::sqrt(double(nrm[0]) * nrm[0] + double(nrm[1]) * nrm[1] + double(nrm[2]) * nrm[2]);
  const double d[3] = {eye[0] - pos[0], eye[1] - pos[1], eye[2] - pos[2]};
  const double dl = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
  s.inv_nl = nl > 0 ? 1.0 / nl : 0.0;
  s.inv_dl = dl > 0 ? 1.0 / dl : 0.0;
  for (int i = 0; i < 3; ++i) {
    s.n[i] = nrm[i] * s.inv_nl;
    s.l[i] = d[i] * s.inv_dl;
  }
  s.c = s.n[0] * s.l[0] + s.n[1] * s.l[1] + s.n[2] * s.l[2];
  double L = s.c, dL = 1.0;
  if (sp.two_sided && L < 0) {
    L = -L;
    dL = -1.0;
  }
  if (L <= 0) {
    L = 0;
    dL = 0;
  }
  s.k = sp.ambient + sp.light_power * kInvPi * L;
  s.dk_dc = sp.light_power * kInvPi * dL;
  return s;
}

// How shade()'s attributes are laid out (SurfaceAttributes).
struct Layout {
  bool normals_per_face;
  AlbedoSource albedo;
};

// One pixel's face, its corners and barycentric weights (1 − u − v, u, v).
template <typename scalar_t>
struct Corners {
  int64_t f;
  const int64_t* v;
  scalar_t w[3];
};

template <typename scalar_t>
inline void lerp(const scalar_t* a, const Corners<scalar_t>& k, scalar_t* out) {
  const scalar_t *a0 = a + 3 * k.v[0], *a1 = a + 3 * k.v[1], *a2 = a + 3 * k.v[2];
  for (int c = 0; c < 3; ++c) out[c] = k.w[0] * a0[c] + k.w[1] * a1[c] + k.w[2] * a2[c];
}

// The pixel's interpolated position, normal and albedo.
template <typename scalar_t>
struct Surface {
  scalar_t P[3], N[3], A[3];
};

template <typename scalar_t>
inline Surface<scalar_t> surface_at(const scalar_t* pos, const scalar_t* nrm, const scalar_t* alb, Layout L,
                                    int64_t p, const Corners<scalar_t>& k) {
  Surface<scalar_t> s;
  lerp(pos, k, s.P);
  if (L.normals_per_face) {
    for (int c = 0; c < 3; ++c) s.N[c] = nrm[3 * k.f + c];
  } else {
    lerp(nrm, k, s.N);
  }
  switch (L.albedo) {
    case AlbedoSource::Pixel:
      for (int c = 0; c < 3; ++c) s.A[c] = alb[3 * p + c];
      break;
    case AlbedoSource::Vertex: lerp(alb, k, s.A); break;
    case AlbedoSource::Face:
      for (int c = 0; c < 3; ++c) s.A[c] = alb[3 * k.f + c];
      break;
  }
  return s;
}

template <typename scalar_t>
inline Corners<scalar_t> corners_at(const scalar_t* r, const int64_t* tri) {
  Corners<scalar_t> k;
  k.f = static_cast<int64_t>(r[3]) - 1;
  k.v = tri + 3 * k.f;
  k.w[1] = r[0];
  k.w[2] = r[1];
  k.w[0] = scalar_t(1) - r[0] - r[1];
  return k;
}

template <typename scalar_t>
void shade_forward(const at::Tensor& pos_t, const at::Tensor& nrm_t, const at::Tensor& alb_t, const at::Tensor& rast_t,
                   const at::Tensor& tri_t, const at::Tensor& light_t, const ShadeParams& sp, Layout L,
                   at::Tensor& out_t) {
  const int64_t B = rast_t.size(0), HW = rast_t.size(1) * rast_t.size(2);
  const scalar_t *pos = pos_t.data_ptr<scalar_t>(), *nrm = nrm_t.data_ptr<scalar_t>(),
                 *alb = alb_t.data_ptr<scalar_t>(), *rast = rast_t.data_ptr<scalar_t>();
  const int64_t* tri = tri_t.data_ptr<int64_t>();
  const double* light = light_t.data_ptr<double>();
  scalar_t* out = out_t.data_ptr<scalar_t>();
  at::parallel_for(0, B * HW, 4096, [&](int64_t begin, int64_t end) {
    for (int64_t p = begin; p < end; ++p) {
      scalar_t* o = out + p * 3;
      const scalar_t* r = rast + p * 4;
      if (r[3] == scalar_t(0)) {
        for (int c = 0; c < 3; ++c) o[c] = static_cast<scalar_t>(sp.background[static_cast<size_t>(c)]);
        continue;
      }
      const Corners<scalar_t> k = corners_at(r, tri);
      const Surface<scalar_t> x = surface_at(pos, nrm, alb, L, p, k);
      const PixelShade s = shade_pixel(x.N, x.P, light + (p / HW) * 3, sp);
      for (int c = 0; c < 3; ++c) o[c] = static_cast<scalar_t>(x.A[c] * s.k);
    }
  });
}

// Per-thread gradient accumulators (double) of one attribute tensor, summed in thread order.
struct Accumulator {
  int64_t size = 0;
  std::vector<double> data;
  void init(int64_t n, int threads) {
    size = n;
    data.assign(static_cast<size_t>(n) * static_cast<size_t>(threads), 0.0);
  }
  double* of(int thread) { return size ? data.data() + static_cast<size_t>(size) * static_cast<size_t>(thread) : nullptr; }
  template <typename scalar_t>
  void reduce_into(at::Tensor& out, int threads) const {
    scalar_t* o = out.data_ptr<scalar_t>();
    at::parallel_for(0, size, 1 << 14, [&](int64_t begin, int64_t end) {
      for (int64_t i = begin; i < end; ++i) {
        double s = 0;
        for (int t = 0; t < threads; ++t) s += data[static_cast<size_t>(size) * static_cast<size_t>(t) + static_cast<size_t>(i)];
        o[i] = static_cast<scalar_t>(s);
      }
    });
  }
};

inline void scatter3(double* g, const int64_t* v, const double* w, const double* x) {
  for (int k = 0; k < 3; ++k)
    for (int c = 0; c < 3; ++c) g[3 * v[k] + c] += w[k] * x[c];
}

// Gradients of shade_forward: `gpos`, `gnrm`, `galb`, `grast` are filled where defined (all of
// each, zeros included).
template <typename scalar_t>
void shade_backward(const at::Tensor& pos_t, const at::Tensor& nrm_t, const at::Tensor& alb_t, const at::Tensor& rast_t,
                    const at::Tensor& tri_t, const at::Tensor& light_t, const ShadeParams& sp, Layout L,
                    const at::Tensor& grad_t, at::Tensor& gpos_t, at::Tensor& gnrm_t, at::Tensor& galb_t,
                    at::Tensor& grast_t) {
  const int64_t B = rast_t.size(0), HW = rast_t.size(1) * rast_t.size(2);
  const scalar_t *pos = pos_t.data_ptr<scalar_t>(), *nrm = nrm_t.data_ptr<scalar_t>(),
                 *alb = alb_t.data_ptr<scalar_t>(), *rast = rast_t.data_ptr<scalar_t>(),
                 *grad = grad_t.data_ptr<scalar_t>();
  const int64_t* tri = tri_t.data_ptr<int64_t>();
  const double* light = light_t.data_ptr<double>();
  const bool pixel_albedo = L.albedo == AlbedoSource::Pixel;
  scalar_t* galb_pixel = galb_t.defined() && pixel_albedo ? galb_t.data_ptr<scalar_t>() : nullptr;
  scalar_t* grast = grast_t.defined() ? grast_t.data_ptr<scalar_t>() : nullptr;
  const int threads = at::get_num_threads();
  Accumulator apos, anrm, aalb;
  if (gpos_t.defined()) apos.init(gpos_t.numel(), threads);
  if (gnrm_t.defined()) anrm.init(gnrm_t.numel(), threads);
  if (galb_t.defined() && !pixel_albedo) aalb.init(galb_t.numel(), threads);
  at::parallel_for(0, B * HW, 4096, [&](int64_t begin, int64_t end) {
    const int t = at::get_thread_num();
    double *gp_acc = apos.of(t), *gn_acc = anrm.of(t), *ga_acc = aalb.of(t);
    for (int64_t p = begin; p < end; ++p) {
      const scalar_t* r = rast + p * 4;
      if (grast)
        for (int c = 0; c < 4; ++c) grast[p * 4 + c] = scalar_t(0);
      if (r[3] == scalar_t(0)) {
        if (galb_pixel)
          for (int c = 0; c < 3; ++c) galb_pixel[3 * p + c] = scalar_t(0);
        continue;
      }
      const Corners<scalar_t> k = corners_at(r, tri);
      const Surface<scalar_t> x = surface_at(pos, nrm, alb, L, p, k);
      const PixelShade s = shade_pixel(x.N, x.P, light + (p / HW) * 3, sp);
      const scalar_t* go = grad + p * 3;
      double gA[3], gk = 0;
      for (int c = 0; c < 3; ++c) {
        gA[c] = go[c] * s.k;
        gk += go[c] * double(x.A[c]);
      }
      // c = n̂·l̂ with n̂ = N/|N|, l̂ = D/|D|, D = eye − position.
      double gN[3] = {0, 0, 0}, gP[3] = {0, 0, 0};
      const double gc = gk * s.dk_dc;
      if (gc != 0) {
        const double gnh[3] = {gc * s.l[0], gc * s.l[1], gc * s.l[2]};
        const double glh[3] = {gc * s.n[0], gc * s.n[1], gc * s.n[2]};
        const double ndg = s.n[0] * gnh[0] + s.n[1] * gnh[1] + s.n[2] * gnh[2];
        const double ldg = s.l[0] * glh[0] + s.l[1] * glh[1] + s.l[2] * glh[2];
        for (int i = 0; i < 3; ++i) {
          gN[i] = (gnh[i] - s.n[i] * ndg) * s.inv_nl;
          gP[i] = -(glh[i] - s.l[i] * ldg) * s.inv_dl;
        }
      }
      const double w[3] = {k.w[0], k.w[1], k.w[2]};
      if (gp_acc) scatter3(gp_acc, k.v, w, gP);
      if (gn_acc) {
        if (L.normals_per_face) {
          for (int c = 0; c < 3; ++c) gn_acc[3 * k.f + c] += gN[c];
        } else {
          scatter3(gn_acc, k.v, w, gN);
        }
      }
      if (galb_pixel) {
        for (int c = 0; c < 3; ++c) galb_pixel[3 * p + c] = static_cast<scalar_t>(gA[c]);
      } else if (ga_acc) {
        if (L.albedo == AlbedoSource::Face) {
          for (int c = 0; c < 3; ++c) ga_acc[3 * k.f + c] += gA[c];
        } else {
          scatter3(ga_acc, k.v, w, gA);
        }
      }
      if (grast) {
        // d/du, d/dv of an interpolated attribute a: a[v1] − a[v0], a[v2] − a[v0].
        double gu = 0, gv = 0;
        auto add = [&](const scalar_t* a, const double* g) {
          const scalar_t *a0 = a + 3 * k.v[0], *a1 = a + 3 * k.v[1], *a2 = a + 3 * k.v[2];
          for (int c = 0; c < 3; ++c) {
            gu += g[c] * (a1[c] - a0[c]);
            gv += g[c] * (a2[c] - a0[c]);
          }
        };
        add(pos, gP);
        if (!L.normals_per_face) add(nrm, gN);
        if (L.albedo == AlbedoSource::Vertex) add(alb, gA);
        grast[p * 4] = static_cast<scalar_t>(gu);
        grast[p * 4 + 1] = static_cast<scalar_t>(gv);
      }
    }
  });
  if (gpos_t.defined()) apos.reduce_into<scalar_t>(gpos_t, threads);
  if (gnrm_t.defined()) anrm.reduce_into<scalar_t>(gnrm_t, threads);
  if (galb_t.defined() && !pixel_albedo) aalb.reduce_into<scalar_t>(galb_t, threads);
}

class ShadeFunction : public torch::autograd::Function<ShadeFunction> {
 public:
  static at::Tensor forward(AutogradContext* ctx, const at::Tensor& pos, const at::Tensor& nrm, const at::Tensor& alb,
                            const at::Tensor& rast, const at::Tensor& tri, const at::Tensor& light,
                            std::vector<double> params, int64_t normals_per_face, int64_t albedo_source) {
    const ShadeParams sp = unpack(params);
    const Layout L{normals_per_face != 0, static_cast<AlbedoSource>(albedo_source)};
    at::Tensor out = at::empty({rast.size(0), rast.size(1), rast.size(2), 3}, rast.options());
    AT_DISPATCH_FLOATING_TYPES(rast.scalar_type(), "shade",
                               [&] { shade_forward<scalar_t>(pos, nrm, alb, rast, tri, light, sp, L, out); });
    ctx->save_for_backward({pos, nrm, alb, rast, tri, light});
    ctx->saved_data["params"] = params;
    ctx->saved_data["normals_per_face"] = normals_per_face;
    ctx->saved_data["albedo_source"] = albedo_source;
    return out;
  }
  static variable_list backward(AutogradContext* ctx, variable_list grad_outputs) {
    const auto s = ctx->get_saved_variables();
    const auto pv = ctx->saved_data["params"].toDoubleVector();
    const ShadeParams sp = unpack(std::vector<double>(pv.begin(), pv.end()));
    const Layout L{ctx->saved_data["normals_per_face"].toInt() != 0,
                   static_cast<AlbedoSource>(ctx->saved_data["albedo_source"].toInt())};
    const at::Tensor grad = grad_outputs[0].contiguous();
    at::Tensor gpos, gnrm, galb, grast;
    if (ctx->needs_input_grad(0)) gpos = at::empty_like(s[0]);
    if (ctx->needs_input_grad(1)) gnrm = at::empty_like(s[1]);
    if (ctx->needs_input_grad(2)) galb = at::empty_like(s[2]);
    if (ctx->needs_input_grad(3)) grast = at::empty_like(s[3]);  // every pixel written
    AT_DISPATCH_FLOATING_TYPES(s[3].scalar_type(), "shade_backward", [&] {
      shade_backward<scalar_t>(s[0], s[1], s[2], s[3], s[4], s[5], sp, L, grad, gpos, gnrm, galb, grast);
    });
    return {gpos, gnrm, galb, grast, at::Tensor(), at::Tensor(), at::Tensor(), at::Tensor(), at::Tensor()};
  }
  static std::vector<double> pack(const ShadeParams& sp) {
    return {sp.ambient, sp.light_power, sp.two_sided ? 1.0 : 0.0, sp.background[0], sp.background[1],
            sp.background[2]};
  }
  static ShadeParams unpack(const std::vector<double>& v) {
    ShadeParams sp;
    sp.ambient = v[0];
    sp.light_power = v[1];
    sp.two_sided = v[2] != 0;
    sp.background = {v[3], v[4], v[5]};
    return sp;
  }
};

template <typename T>
inline T srgb_encode(T x) {
  return x <= T(0.0031308) ? T(12.92) * x : T(1.055) * std::pow(x, T(1.0 / 2.4)) - T(0.055);
}

class SrgbFunction : public torch::autograd::Function<SrgbFunction> {
 public:
  static at::Tensor forward(AutogradContext* ctx, const at::Tensor& x) {
    at::Tensor out = at::empty_like(x);
    AT_DISPATCH_FLOATING_TYPES(x.scalar_type(), "linear_to_srgb", [&] {
      const scalar_t* in = x.data_ptr<scalar_t>();
      scalar_t* o = out.data_ptr<scalar_t>();
      at::parallel_for(0, x.numel(), 8192, [&](int64_t b, int64_t e) {
        for (int64_t i = b; i < e; ++i) {
          const scalar_t v = in[i];
          o[i] = v <= scalar_t(0) ? scalar_t(0) : (v >= scalar_t(1) ? scalar_t(1) : srgb_encode(v));
        }
      });
    });
    ctx->save_for_backward({x, out});
    return out;
  }
  static variable_list backward(AutogradContext* ctx, variable_list grad_outputs) {
    const at::Tensor x = ctx->get_saved_variables()[0];
    const at::Tensor y = ctx->get_saved_variables()[1];
    const at::Tensor g = grad_outputs[0].contiguous();
    at::Tensor gx = at::empty_like(x);
    AT_DISPATCH_FLOATING_TYPES(x.scalar_type(), "linear_to_srgb_backward", [&] {
      const scalar_t* in = x.data_ptr<scalar_t>();
      const scalar_t* out = y.data_ptr<scalar_t>();
      const scalar_t* gi = g.data_ptr<scalar_t>();
      scalar_t* o = gx.data_ptr<scalar_t>();
      at::parallel_for(0, x.numel(), 8192, [&](int64_t b, int64_t e) {
        for (int64_t i = b; i < e; ++i) {
          const scalar_t v = in[i];
          // d/dx (1.055·x^(1/2.4) − 0.055) = (y + 0.055) / (2.4·x): no second pow.
          o[i] = (v <= scalar_t(0) || v >= scalar_t(1)) ? scalar_t(0)
                 : v <= scalar_t(0.0031308)             ? gi[i] * scalar_t(12.92)
                                                        : gi[i] * (out[i] + scalar_t(0.055)) / (scalar_t(2.4) * v);
        }
      });
    });
    return {gx};
  }
};

}  // namespace

at::Tensor shade(const SurfaceAttributes& surface, const at::Tensor& tri, const at::Tensor& rast,
                 const at::Tensor& light, const ShadeParams& params, RenderBackend backend) {
  detail::check_shape("shade", "rast", rast, {-1, -1, -1, 4}, "[B, H, W, 4]");
  detail::check_floating("shade", "rast", rast);
  const int64_t B = rast.size(0), H = rast.size(1), W = rast.size(2);
  detail::check_shape("shade", "tri", tri, {-1, 3}, "[m, 3]");
  const int64_t m = tri.size(0);
  detail::check_shape("shade", "positions", surface.positions, {-1, 3}, "[n, 3]");
  const int64_t n = surface.positions.size(0);
  if (surface.normals_per_face) {
    detail::check_shape("shade", "normals", surface.normals, {m, 3}, "[m, 3] (per face)");
  } else {
    detail::check_shape("shade", "normals", surface.normals, {n, 3}, "[n, 3] (per vertex)");
  }
  switch (surface.albedo_source) {
    case AlbedoSource::Pixel: detail::check_shape("shade", "albedo", surface.albedo, {B, H, W, 3}, "[B, H, W, 3]"); break;
    case AlbedoSource::Vertex: detail::check_shape("shade", "albedo", surface.albedo, {n, 3}, "[n, 3] (per vertex)"); break;
    case AlbedoSource::Face: detail::check_shape("shade", "albedo", surface.albedo, {m, 3}, "[m, 3] (per face)"); break;
  }
  detail::check_shape("shade", "light", light, {B, 3}, "[B, 3]");
  detail::check_same("shade", "positions", surface.positions, rast, "rast");
  detail::check_same("shade", "normals", surface.normals, rast, "rast");
  detail::check_same("shade", "albedo", surface.albedo, rast, "rast");
  const bool tensor = detail::use_tensor_backend(backend, rast.device().is_cpu(), "shade", rast.device().str());
  DRAGD3D_CHECK(tri.scalar_type() == at::kInt || tri.scalar_type() == at::kLong,
                "shade: tri must be int32 or int64, got {}", std::string(c10::toString(tri.scalar_type())));
  const at::Tensor tri64 = tri.to(rast.device(), at::kLong).contiguous();
  if (m > 0) {
    const int64_t lo = tri64.min().item<int64_t>(), hi = tri64.max().item<int64_t>();
    DRAGD3D_CHECK(lo >= 0 && hi < n, "shade: tri indexes vertex {} but positions has {} rows", lo < 0 ? lo : hi, n);
  }
  if (tensor) {
    SurfaceAttributes s = surface;
    s.positions = s.positions.contiguous();
    s.normals = s.normals.contiguous();
    s.albedo = s.albedo.contiguous();
    return detail::shade_tensor(s, tri64, rast.contiguous(), light.detach(), params);
  }
  return ShadeFunction::apply(surface.positions.contiguous(), surface.normals.contiguous(),
                              surface.albedo.contiguous(), rast.contiguous(), tri64,
                              light.detach().to(at::kDouble).contiguous(), ShadeFunction::pack(params),
                              surface.normals_per_face ? 1 : 0, static_cast<int64_t>(surface.albedo_source));
}

at::Tensor linear_to_srgb(const at::Tensor& linear, RenderBackend backend) {
  DRAGD3D_CHECK(linear.defined(), "linear_to_srgb: input is undefined");
  detail::check_floating("linear_to_srgb", "input", linear);
  if (detail::use_tensor_backend(backend, linear.device().is_cpu(), "linear_to_srgb", linear.device().str()))
    return detail::linear_to_srgb_tensor(linear);
  return SrgbFunction::apply(linear.contiguous());
}

at::Tensor srgb_to_linear(const at::Tensor& srgb) {
  const at::Tensor x = srgb.clamp(0, 1);
  return at::where(x <= 0.04045, x / 12.92, at::pow((x + 0.055) / 1.055, 2.4));
}

double linear_to_srgb(double linear) { return srgb_encode(std::min(1.0, std::max(0.0, linear))); }

double srgb_to_linear(double s) {
  s = std::min(1.0, std::max(0.0, s));
  return s <= 0.04045 ? s / 12.92 : std::pow((s + 0.055) / 1.055, 2.4);
}

}  // namespace dragd3d
