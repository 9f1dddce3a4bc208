#include "dragd3d/render/texture.h"

#include <ATen/ATen.h>
#include <ATen/Parallel.h>
#include <torch/csrc/autograd/custom_function.h>

#include <cmath>
#include <vector>

#include "dragd3d/render/op_checks.h"

namespace dragd3d {

namespace {

using torch::autograd::AutogradContext;
using torch::autograd::variable_list;

struct Taps {
  int64_t i0, i1, j0, j1;  // texel rows / columns
  double fx, fy;           // weights of j1 and i1
};

inline int64_t wrap_index(int64_t i, int64_t n, bool repeat) {
  if (repeat) {
    i %= n;
    return i < 0 ? i + n : i;
  }
  return i < 0 ? 0 : (i >= n ? n - 1 : i);
}

inline Taps taps(double u, double v, int64_t Ht, int64_t Wt, bool repeat) {
  const double x = u * Wt - 0.5, y = (1.0 - v) * Ht - 0.5;
  const double xf = std::floor(x), yf = std::floor(y);
  Taps t;
  t.fx = x - xf;
  t.fy = y - yf;
  const int64_t j = static_cast<int64_t>(xf), i = static_cast<int64_t>(yf);
  t.j0 = wrap_index(j, Wt, repeat);
  t.j1 = wrap_index(j + 1, Wt, repeat);
  t.i0 = wrap_index(i, Ht, repeat);
  t.i1 = wrap_index(i + 1, Ht, repeat);
  return t;
}

inline bool finite_uv(double u, double v) { return std::isfinite(u) && std::isfinite(v) && std::abs(u) < 1e9 && std::abs(v) < 1e9; }

template <typename scalar_t>
void tex_forward(const at::Tensor& tex_t, const at::Tensor& uv_t, const at::Tensor& rast_t, bool repeat,
                 at::Tensor& out_t) {
  const int64_t Ht = tex_t.size(0), Wt = tex_t.size(1), C = tex_t.size(2);
  const int64_t P = uv_t.numel() / 2;
  const scalar_t* tex = tex_t.data_ptr<scalar_t>();
  const scalar_t* uv = uv_t.data_ptr<scalar_t>();
  const scalar_t* rast = rast_t.defined() ? rast_t.data_ptr<scalar_t>() : nullptr;
  scalar_t* out = out_t.data_ptr<scalar_t>();
  at::parallel_for(0, P, 4096, [&](int64_t begin, int64_t end) {
    for (int64_t p = begin; p < end; ++p) {
      scalar_t* o = out + p * C;
      const double u = uv[2 * p], v = uv[2 * p + 1];
      if ((rast && rast[p * 4 + 3] == scalar_t(0)) || !finite_uv(u, v)) {
        for (int64_t c = 0; c < C; ++c) o[c] = scalar_t(0);
        continue;
      }
      const Taps t = taps(u, v, Ht, Wt, repeat);
      const scalar_t* t00 = tex + (t.i0 * Wt + t.j0) * C;
      const scalar_t* t01 = tex + (t.i0 * Wt + t.j1) * C;
      const scalar_t* t10 = tex + (t.i1 * Wt + t.j0) * C;
      const scalar_t* t11 = tex + (t.i1 * Wt + t.j1) * C;
      const double w00 = (1 - t.fx) * (1 - t.fy), w01 = t.fx * (1 - t.fy), w10 = (1 - t.fx) * t.fy, w11 = t.fx * t.fy;
      for (int64_t c = 0; c < C; ++c)
        o[c] = static_cast<scalar_t>(w00 * t00[c] + w01 * t01[c] + w10 * t10[c] + w11 * t11[c]);
    }
  });
}

template <typename scalar_t>
void tex_backward(const at::Tensor& tex_t, const at::Tensor& uv_t, const at::Tensor& rast_t, bool repeat,
                  const at::Tensor& grad_t, at::Tensor* gtex_t, at::Tensor* guv_t) {
  const int64_t Ht = tex_t.size(0), Wt = tex_t.size(1), C = tex_t.size(2);
  const int64_t P = uv_t.numel() / 2;
  const scalar_t* tex = tex_t.data_ptr<scalar_t>();
  const scalar_t* uv = uv_t.data_ptr<scalar_t>();
  const scalar_t* rast = rast_t.defined() ? rast_t.data_ptr<scalar_t>() : nullptr;
  const scalar_t* grad = grad_t.data_ptr<scalar_t>();
  scalar_t* guv = guv_t ? guv_t->data_ptr<scalar_t>() : nullptr;
  // The texture gradient is a scatter; it is only needed when fitting textures, so it runs on
  // one thread (deterministic) while the UV gradient runs in parallel.
  if (gtex_t) {
    std::vector<double> acc(static_cast<size_t>(Ht * Wt * C), 0.0);
    for (int64_t p = 0; p < P; ++p) {
      const double u = uv[2 * p], v = uv[2 * p + 1];
      if ((rast && rast[p * 4 + 3] == scalar_t(0)) || !finite_uv(u, v)) continue;
      const Taps t = taps(u, v, Ht, Wt, repeat);
      const double w00 = (1 - t.fx) * (1 - t.fy), w01 = t.fx * (1 - t.fy), w10 = (1 - t.fx) * t.fy, w11 = t.fx * t.fy;
      const scalar_t* go = grad + p * C;
      for (int64_t c = 0; c < C; ++c) {
        acc[static_cast<size_t>((t.i0 * Wt + t.j0) * C + c)] += w00 * go[c];
        acc[static_cast<size_t>((t.i0 * Wt + t.j1) * C + c)] += w01 * go[c];
        acc[static_cast<size_t>((t.i1 * Wt + t.j0) * C + c)] += w10 * go[c];
        acc[static_cast<size_t>((t.i1 * Wt + t.j1) * C + c)] += w11 * go[c];
      }
    }
    scalar_t* gt = gtex_t->data_ptr<scalar_t>();
    for (size_t i = 0; i < acc.size(); ++i) gt[i] = static_cast<scalar_t>(acc[i]);
  }
  if (guv) {
    at::parallel_for(0, P, 4096, [&](int64_t begin, int64_t end) {
      for (int64_t p = begin; p < end; ++p) {
        const double u = uv[2 * p], v = uv[2 * p + 1];
        guv[2 * p] = guv[2 * p + 1] = scalar_t(0);
        if ((rast && rast[p * 4 + 3] == scalar_t(0)) || !finite_uv(u, v)) continue;
        const Taps t = taps(u, v, Ht, Wt, repeat);
        const scalar_t* t00 = tex + (t.i0 * Wt + t.j0) * C;
        const scalar_t* t01 = tex + (t.i0 * Wt + t.j1) * C;
        const scalar_t* t10 = tex + (t.i1 * Wt + t.j0) * C;
        const scalar_t* t11 = tex + (t.i1 * Wt + t.j1) * C;
        const scalar_t* go = grad + p * C;
        double gx = 0, gy = 0;
        for (int64_t c = 0; c < C; ++c) {
          gx += go[c] * ((1 - t.fy) * (t01[c] - t00[c]) + t.fy * (t11[c] - t10[c]));
          gy += go[c] * ((1 - t.fx) * (t10[c] - t00[c]) + t.fx * (t11[c] - t01[c]));
        }
        // x = u·Wt − 0.5, y = (1 − v)·Ht − 0.5.
        guv[2 * p] = static_cast<scalar_t>(gx * Wt);
        guv[2 * p + 1] = static_cast<scalar_t>(-gy * Ht);
      }
    });
  }
}

class TextureFunction : public torch::autograd::Function<TextureFunction> {
 public:
  static at::Tensor forward(AutogradContext* ctx, const at::Tensor& tex, const at::Tensor& uv, const at::Tensor& rast,
                            bool repeat) {
    std::vector<int64_t> shape(uv.sizes().begin(), uv.sizes().end());
    shape.back() = tex.size(2);
    at::Tensor out = at::empty(shape, tex.options());
    AT_DISPATCH_FLOATING_TYPES(tex.scalar_type(), "texture_sample",
                               [&] { tex_forward<scalar_t>(tex, uv, rast, repeat, out); });
    ctx->save_for_backward({tex, uv, rast});
    ctx->saved_data["repeat"] = repeat;
    return out;
  }
  static variable_list backward(AutogradContext* ctx, variable_list grad_outputs) {
    const auto s = ctx->get_saved_variables();
    const bool repeat = ctx->saved_data["repeat"].toBool();
    const at::Tensor grad = grad_outputs[0].contiguous();
    at::Tensor gtex, guv;
    if (ctx->needs_input_grad(0)) gtex = at::empty_like(s[0]);
    if (ctx->needs_input_grad(1)) guv = at::empty_like(s[1]);
    AT_DISPATCH_FLOATING_TYPES(s[0].scalar_type(), "texture_sample_backward", [&] {
      tex_backward<scalar_t>(s[0], s[1], s[2], repeat, grad, gtex.defined() ? &gtex : nullptr,
                             guv.defined() ? &guv : nullptr);
    });
    return {gtex, guv, at::Tensor(), at::Tensor()};
  }
};

}  // namespace

at::Tensor texture_sample(const at::Tensor& texture, const at::Tensor& uv, const at::Tensor& rast, TextureWrap wrap) {
  detail::check_shape("texture_sample", "texture", texture, {-1, -1, -1}, "[Ht, Wt, C]");
  detail::check_floating("texture_sample", "texture", texture);
  DRAGD3D_CHECK(texture.size(0) > 0 && texture.size(1) > 0 && texture.size(2) > 0,
                "texture_sample: texture must be non-empty, got {}", detail::shape_str(texture));
  detail::check_shape("texture_sample", "uv", uv, {-1, -1, -1, 2}, "[B, H, W, 2]");
  detail::check_same("texture_sample", "uv", uv, texture, "texture");
  DRAGD3D_CHECK(texture.device().is_cpu(), "texture_sample: only the CPU implementation exists, got {}",
                texture.device().str());
  at::Tensor r;
  if (rast.defined()) {
    detail::check_shape("texture_sample", "rast", rast, {uv.size(0), uv.size(1), uv.size(2), 4}, "[B, H, W, 4]");
    detail::check_same("texture_sample", "rast", rast, texture, "texture");
    r = rast.detach().contiguous();
  }
  return TextureFunction::apply(texture.contiguous(), uv.contiguous(), r, wrap == TextureWrap::Repeat);
}

}  // namespace dragd3d
