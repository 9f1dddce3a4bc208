#include "dragd3d/render/shade.h"

#include <ATen/ATen.h>
#include <ATen/Parallel.h>
#include <torch/csrc/autograd/custom_function.h>

#include <cmath>

#include "dragd3d/render/op_checks.h"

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

template <typename scalar_t>
void shade_forward(const at::Tensor& albedo_t, const at::Tensor& nrm_t, const at::Tensor& pos_t,
                   const at::Tensor& rast_t, const at::Tensor& light_t, const ShadeParams& sp, at::Tensor& out_t) {
  const int64_t B = rast_t.size(0), HW = rast_t.size(1) * rast_t.size(2);
  const scalar_t *albedo = albedo_t.data_ptr<scalar_t>(), *nrm = nrm_t.data_ptr<scalar_t>(),
                 *pos = pos_t.data_ptr<scalar_t>(), *rast = rast_t.data_ptr<scalar_t>();
  const double* light = light_t.data_ptr<double>();
  scalar_t* out = out_t.data_ptr<scalar_t>();
  at::parallel_for(0, B * HW, 4096, [&](int64_t begin, int64_t end) {
    for (int64_t p = begin; p < end; ++p) {
      scalar_t* o = out + p * 3;
      if (rast[p * 4 + 3] == scalar_t(0)) {
        for (int c = 0; c < 3; ++c) o[c] = static_cast<scalar_t>(sp.background[static_cast<size_t>(c)]);
        continue;
      }
      const PixelShade s = shade_pixel(nrm + p * 3, pos + p * 3, light + (p / HW) * 3, sp);
      for (int c = 0; c < 3; ++c) o[c] = static_cast<scalar_t>(albedo[p * 3 + c] * s.k);
    }
  });
}

template <typename scalar_t>
void shade_backward(const at::Tensor& albedo_t, const at::Tensor& nrm_t, const at::Tensor& pos_t,
                    const at::Tensor& rast_t, const at::Tensor& light_t, const ShadeParams& sp,
                    const at::Tensor& grad_t, at::Tensor& ga_t, at::Tensor& gn_t, at::Tensor& gp_t) {
  const int64_t B = rast_t.size(0), HW = rast_t.size(1) * rast_t.size(2);
  const scalar_t *albedo = albedo_t.data_ptr<scalar_t>(), *nrm = nrm_t.data_ptr<scalar_t>(),
                 *pos = pos_t.data_ptr<scalar_t>(), *rast = rast_t.data_ptr<scalar_t>(),
                 *grad = grad_t.data_ptr<scalar_t>();
  const double* light = light_t.data_ptr<double>();
  scalar_t *ga = ga_t.data_ptr<scalar_t>(), *gn = gn_t.data_ptr<scalar_t>(), *gp = gp_t.data_ptr<scalar_t>();
  at::parallel_for(0, B * HW, 4096, [&](int64_t begin, int64_t end) {
    for (int64_t p = begin; p < end; ++p) {
      for (int c = 0; c < 3; ++c) ga[p * 3 + c] = gn[p * 3 + c] = gp[p * 3 + c] = scalar_t(0);
      if (rast[p * 4 + 3] == scalar_t(0)) continue;
      const PixelShade s = shade_pixel(nrm + p * 3, pos + p * 3, light + (p / HW) * 3, sp);
      const scalar_t* go = grad + p * 3;
      double gk = 0;
      for (int c = 0; c < 3; ++c) {
        ga[p * 3 + c] = static_cast<scalar_t>(go[c] * s.k);
        gk += go[c] * albedo[p * 3 + c];
      }
      const double gc = gk * s.dk_dc;
      if (gc == 0) continue;
      // c = n̂·l̂ with n̂ = N/|N|, l̂ = D/|D|, D = eye − position.
      const double gnh[3] = {gc * s.l[0], gc * s.l[1], gc * s.l[2]};
      const double glh[3] = {gc * s.n[0], gc * s.n[1], gc * s.n[2]};
      const double ndg = s.n[0] * gnh[0] + s.n[1] * gnh[1] + s.n[2] * gnh[2];
      const double ldg = s.l[0] * glh[0] + s.l[1] * glh[1] + s.l[2] * glh[2];
      for (int i = 0; i < 3; ++i) {
        gn[p * 3 + i] = static_cast<scalar_t>((gnh[i] - s.n[i] * ndg) * s.inv_nl);
        gp[p * 3 + i] = static_cast<scalar_t>(-(glh[i] - s.l[i] * ldg) * s.inv_dl);
      }
    }
  });
}

class ShadeFunction : public torch::autograd::Function<ShadeFunction> {
 public:
  static at::Tensor forward(AutogradContext* ctx, const at::Tensor& albedo, const at::Tensor& nrm,
                            const at::Tensor& pos, const at::Tensor& rast, const at::Tensor& light,
                            std::vector<double> params) {
    const ShadeParams sp = unpack(params);
    at::Tensor out = at::empty_like(albedo);
    AT_DISPATCH_FLOATING_TYPES(albedo.scalar_type(), "shade",
                               [&] { shade_forward<scalar_t>(albedo, nrm, pos, rast, light, sp, out); });
    ctx->save_for_backward({albedo, nrm, pos, rast, light});
    ctx->saved_data["params"] = params;
    return out;
  }
  static variable_list backward(AutogradContext* ctx, variable_list grad_outputs) {
    const auto s = ctx->get_saved_variables();
    const auto pv = ctx->saved_data["params"].toDoubleVector();
    const ShadeParams sp = unpack(std::vector<double>(pv.begin(), pv.end()));
    const at::Tensor grad = grad_outputs[0].contiguous();
    at::Tensor ga = at::empty_like(s[0]), gn = at::empty_like(s[1]), gp = at::empty_like(s[2]);
    AT_DISPATCH_FLOATING_TYPES(s[0].scalar_type(), "shade_backward",
                               [&] { shade_backward<scalar_t>(s[0], s[1], s[2], s[3], s[4], sp, grad, ga, gn, gp); });
    return {ga, gn, gp, at::Tensor(), at::Tensor(), at::Tensor()};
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

at::Tensor shade(const at::Tensor& albedo, const at::Tensor& normal, const at::Tensor& position,
                 const at::Tensor& rast, const at::Tensor& light, const ShadeParams& params) {
  detail::check_shape("shade", "rast", rast, {-1, -1, -1, 4}, "[B, H, W, 4]");
  detail::check_floating("shade", "rast", rast);
  const int64_t B = rast.size(0), H = rast.size(1), W = rast.size(2);
  detail::check_shape("shade", "albedo", albedo, {B, H, W, 3}, "[B, H, W, 3]");
  detail::check_shape("shade", "normal", normal, {B, H, W, 3}, "[B, H, W, 3]");
  detail::check_shape("shade", "position", position, {B, H, W, 3}, "[B, H, W, 3]");
  detail::check_shape("shade", "light", light, {B, 3}, "[B, 3]");
  detail::check_same("shade", "albedo", albedo, rast, "rast");
  detail::check_same("shade", "normal", normal, rast, "rast");
  detail::check_same("shade", "position", position, rast, "rast");
  DRAGD3D_CHECK(rast.device().is_cpu(), "shade: only the CPU implementation exists, got {}", rast.device().str());
  return ShadeFunction::apply(albedo.contiguous(), normal.contiguous(), position.contiguous(),
                              rast.detach().contiguous(), light.detach().to(at::kDouble).contiguous(),
                              ShadeFunction::pack(params));
}

at::Tensor linear_to_srgb(const at::Tensor& linear) {
  DRAGD3D_CHECK(linear.defined(), "linear_to_srgb: input is undefined");
  detail::check_floating("linear_to_srgb", "input", linear);
  DRAGD3D_CHECK(linear.device().is_cpu(), "linear_to_srgb: only the CPU implementation exists");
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
