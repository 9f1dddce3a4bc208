#include "dragd3d/render/interpolate.h"

#include <ATen/ATen.h>
#include <ATen/Parallel.h>
#include <torch/csrc/autograd/custom_function.h>

#include <vector>

#include "dragd3d/render/op_checks.h"
#include "dragd3d/render/tensor_backend.h"

namespace dragd3d {

namespace {

using torch::autograd::AutogradContext;
using torch::autograd::variable_list;

template <typename scalar_t>
void interp_forward(const at::Tensor& attr_t, const at::Tensor& rast_t, const at::Tensor& tri_t, at::Tensor& out_t) {
  const int64_t B = rast_t.size(0), HW = rast_t.size(1) * rast_t.size(2);
  const int64_t n = attr_t.size(1), C = attr_t.size(2), Ba = attr_t.size(0);
  const scalar_t* attr = attr_t.data_ptr<scalar_t>();
  const scalar_t* rast = rast_t.data_ptr<scalar_t>();
  const int64_t* tri = tri_t.data_ptr<int64_t>();
  scalar_t* out = out_t.data_ptr<scalar_t>();
  at::parallel_for(0, B * HW, 4096, [&](int64_t begin, int64_t end) {
    for (int64_t p = begin; p < end; ++p) {
      const scalar_t* r = rast + p * 4;
      scalar_t* o = out + p * C;
      if (r[3] == scalar_t(0)) {
        for (int64_t c = 0; c < C; ++c) o[c] = scalar_t(0);
        continue;
      }
      const int64_t f = static_cast<int64_t>(r[3]) - 1;
      const scalar_t* a = attr + (Ba == 1 ? 0 : p / HW) * n * C;
      const scalar_t* a0 = a + tri[3 * f] * C;
      const scalar_t* a1 = a + tri[3 * f + 1] * C;
      const scalar_t* a2 = a + tri[3 * f + 2] * C;
      const scalar_t u = r[0], v = r[1], w = scalar_t(1) - u - v;
      for (int64_t c = 0; c < C; ++c) o[c] = w * a0[c] + u * a1[c] + v * a2[c];
    }
  });
}

template <typename scalar_t>
void interp_backward(const at::Tensor& attr_t, const at::Tensor& rast_t, const at::Tensor& tri_t,
                     const at::Tensor& grad_t, at::Tensor* gattr_t, at::Tensor* grast_t) {
  const int64_t B = rast_t.size(0), HW = rast_t.size(1) * rast_t.size(2);
  const int64_t n = attr_t.size(1), C = attr_t.size(2), Ba = attr_t.size(0);
  const scalar_t* attr = attr_t.data_ptr<scalar_t>();
  const scalar_t* rast = rast_t.data_ptr<scalar_t>();
  const int64_t* tri = tri_t.data_ptr<int64_t>();
  const scalar_t* grad = grad_t.data_ptr<scalar_t>();
  scalar_t* grast = grast_t ? grast_t->data_ptr<scalar_t>() : nullptr;
  const int nthreads = at::get_num_threads();
  const size_t per = gattr_t ? static_cast<size_t>(Ba * n * C) : 0;
  std::vector<double> acc(per * static_cast<size_t>(nthreads), 0.0);
  at::parallel_for(0, B * HW, 4096, [&](int64_t begin, int64_t end) {
    double* g = gattr_t ? acc.data() + per * static_cast<size_t>(at::get_thread_num()) : nullptr;
    for (int64_t p = begin; p < end; ++p) {
      const scalar_t* r = rast + p * 4;
      if (r[3] == scalar_t(0)) continue;
      const int64_t f = static_cast<int64_t>(r[3]) - 1;
      const int64_t ab = Ba == 1 ? 0 : p / HW;
      const int64_t i0 = tri[3 * f], i1 = tri[3 * f + 1], i2 = tri[3 * f + 2];
      const scalar_t* go = grad + p * C;
      const double u = r[0], v = r[1], w = 1.0 - u - v;
      if (g) {
        double* g0 = g + (ab * n + i0) * C;
        double* g1 = g + (ab * n + i1) * C;
        double* g2 = g + (ab * n + i2) * C;
        for (int64_t c = 0; c < C; ++c) {
          g0[c] += w * go[c];
          g1[c] += u * go[c];
          g2[c] += v * go[c];
        }
      }
      if (grast) {
        const scalar_t* a = attr + ab * n * C;
        const scalar_t *a0 = a + i0 * C, *a1 = a + i1 * C, *a2 = a + i2 * C;
        double gu = 0, gv = 0;
        for (int64_t c = 0; c < C; ++c) {
          gu += go[c] * (a1[c] - a0[c]);
          gv += go[c] * (a2[c] - a0[c]);
        }
        grast[p * 4] = static_cast<scalar_t>(gu);
        grast[p * 4 + 1] = static_cast<scalar_t>(gv);
      }
    }
  });
  if (gattr_t) {
    scalar_t* out = gattr_t->data_ptr<scalar_t>();
    at::parallel_for(0, static_cast<int64_t>(per), 1 << 14, [&](int64_t begin, int64_t end) {
      for (int64_t i = begin; i < end; ++i) {
        double s = 0;
        for (int t = 0; t < nthreads; ++t) s += acc[per * static_cast<size_t>(t) + static_cast<size_t>(i)];
        out[i] = static_cast<scalar_t>(s);
      }
    });
  }
}

class InterpolateFunction : public torch::autograd::Function<InterpolateFunction> {
 public:
  static at::Tensor forward(AutogradContext* ctx, const at::Tensor& attr, const at::Tensor& rast,
                            const at::Tensor& tri) {
    at::Tensor out = at::empty({rast.size(0), rast.size(1), rast.size(2), attr.size(2)}, attr.options());
    AT_DISPATCH_FLOATING_TYPES(attr.scalar_type(), "interpolate",
                               [&] { interp_forward<scalar_t>(attr, rast, tri, out); });
    ctx->save_for_backward({attr, rast, tri});
    return out;
  }
  static variable_list backward(AutogradContext* ctx, variable_list grad_outputs) {
    const auto s = ctx->get_saved_variables();
    const at::Tensor grad = grad_outputs[0].contiguous();
    at::Tensor gattr, grast;
    if (ctx->needs_input_grad(0)) gattr = at::empty_like(s[0]);
    if (ctx->needs_input_grad(1)) grast = at::zeros_like(s[1]);
    AT_DISPATCH_FLOATING_TYPES(s[0].scalar_type(), "interpolate_backward", [&] {
      interp_backward<scalar_t>(s[0], s[1], s[2], grad, gattr.defined() ? &gattr : nullptr,
                                grast.defined() ? &grast : nullptr);
    });
    return {gattr, grast, at::Tensor()};
  }
};

}  // namespace

at::Tensor interpolate(const at::Tensor& attr, const at::Tensor& rast, const at::Tensor& tri, RenderBackend backend) {
  detail::check_shape("interpolate", "rast", rast, {-1, -1, -1, 4}, "[B, H, W, 4]");
  detail::check_floating("interpolate", "rast", rast);
  DRAGD3D_CHECK(attr.defined() && (attr.dim() == 2 || attr.dim() == 3),
                "interpolate: attr must have shape [n, C] or [B, n, C], got {}",
                attr.defined() ? detail::shape_str(attr) : std::string("undefined"));
  detail::check_same("interpolate", "attr", attr, rast, "rast");
  detail::check_shape("interpolate", "tri", tri, {-1, 3}, "[F, 3]");
  const bool tensor = detail::use_tensor_backend(backend, rast.device().is_cpu(), "interpolate", rast.device().str());
  at::Tensor a = attr.dim() == 2 ? attr.unsqueeze(0) : attr;
  DRAGD3D_CHECK(a.size(0) == 1 || a.size(0) == rast.size(0), "interpolate: attr has {} views but rast has {}",
                a.size(0), rast.size(0));
  at::Tensor tri64 = tri.to(rast.device(), at::kLong).contiguous();
  if (tri64.numel() > 0) {
    const int64_t lo = tri64.min().item<int64_t>(), hi = tri64.max().item<int64_t>();
    DRAGD3D_CHECK(lo >= 0 && hi < a.size(1), "interpolate: tri indexes attribute {} but attr has {} rows",
                  lo < 0 ? lo : hi, a.size(1));
  }
  if (tensor) return detail::interpolate_tensor(a.contiguous(), rast.contiguous(), tri64);
  return InterpolateFunction::apply(a.contiguous(), rast.contiguous(), tri64);
}

}  // namespace dragd3d
