#include "dragd3d/render/normals.h"

#include <ATen/ATen.h>
#include <torch/csrc/autograd/custom_function.h>

#include <algorithm>
#include <cmath>
#include <vector>

#include "dragd3d/render/op_checks.h"
#include "dragd3d/render/tensor_backend.h"

namespace dragd3d {

namespace {

using torch::autograd::AutogradContext;
using torch::autograd::variable_list;

// Below this length a summed normal is treated as this length (its direction is meaningless).
constexpr double kMinLength = 1e-20;

inline void cross(const double* a, const double* b, double* out) {
  out[0] = a[1] * b[2] - a[2] * b[1];
  out[1] = a[2] * b[0] - a[0] * b[2];
  out[2] = a[0] * b[1] - a[1] * b[0];
}

// The two edge vectors of face f from its corner 0.
template <typename scalar_t>
inline void edges_of(const scalar_t* V, const int64_t* t, double* e1, double* e2) {
  for (int c = 0; c < 3; ++c) {
    e1[c] = double(V[3 * t[1] + c]) - double(V[3 * t[0] + c]);
    e2[c] = double(V[3 * t[2] + c]) - double(V[3 * t[0] + c]);
  }
}

// Σ over faces of (v1 − v0) × (v2 − v0), per vertex, in double.
template <typename scalar_t>
std::vector<double> summed_normals(const at::Tensor& V_t, const at::Tensor& F_t) {
  const scalar_t* V = V_t.data_ptr<scalar_t>();
  const int64_t* F = F_t.data_ptr<int64_t>();
  std::vector<double> sum(static_cast<size_t>(3 * V_t.size(0)), 0.0);
  for (int64_t f = 0; f < F_t.size(0); ++f) {
    const int64_t* t = F + 3 * f;
    double e1[3], e2[3], n[3];
    edges_of(V, t, e1, e2);
    cross(e1, e2, n);
    for (int k = 0; k < 3; ++k)
      for (int c = 0; c < 3; ++c) sum[static_cast<size_t>(3 * t[k] + c)] += n[c];
  }
  return sum;
}

class VertexNormalsFunction : public torch::autograd::Function<VertexNormalsFunction> {
 public:
  static at::Tensor forward(AutogradContext* ctx, const at::Tensor& V, const at::Tensor& F) {
    at::Tensor out = at::empty_like(V);
    AT_DISPATCH_FLOATING_TYPES(V.scalar_type(), "vertex_normals", [&] {
      const std::vector<double> sum = summed_normals<scalar_t>(V, F);
      scalar_t* o = out.data_ptr<scalar_t>();
      for (int64_t v = 0; v < V.size(0); ++v) {
        const double* s = sum.data() + 3 * v;
        const double inv = 1.0 / std::max(kMinLength, std::sqrt(s[0] * s[0] + s[1] * s[1] + s[2] * s[2]));
        for (int c = 0; c < 3; ++c) o[3 * v + c] = static_cast<scalar_t>(s[c] * inv);
      }
    });
    ctx->save_for_backward({V, F});
    return out;
  }

  static variable_list backward(AutogradContext* ctx, variable_list grad_outputs) {
    const auto saved = ctx->get_saved_variables();
    const at::Tensor &V = saved[0], &F = saved[1];
    const at::Tensor grad = grad_outputs[0].contiguous();
    at::Tensor gV = at::empty_like(V);
    AT_DISPATCH_FLOATING_TYPES(V.scalar_type(), "vertex_normals_backward", [&] {
      const int64_t n = V.size(0);
      const std::vector<double> sum = summed_normals<scalar_t>(V, F);
      const scalar_t* g = grad.data_ptr<scalar_t>();
      // Through the normalisation: d(s/|s|) = (I − ŝŝᵀ)/|s| ds; none where s ≈ 0 (no direction).
      std::vector<double> gs(static_cast<size_t>(3 * n));
      for (int64_t v = 0; v < n; ++v) {
        const double* s = sum.data() + 3 * v;
        const double len = std::sqrt(s[0] * s[0] + s[1] * s[1] + s[2] * s[2]);
        const double gv_in[3] = {double(g[3 * v]), double(g[3 * v + 1]), double(g[3 * v + 2])};
        double* o = gs.data() + 3 * v;
        if (len <= kMinLength) {
          o[0] = o[1] = o[2] = 0.0;
          continue;
        }
        const double u[3] = {s[0] / len, s[1] / len, s[2] / len};
        const double ug = u[0] * gv_in[0] + u[1] * gv_in[1] + u[2] * gv_in[2];
        for (int c = 0; c < 3; ++c) o[c] = (gv_in[c] - u[c] * ug) / len;
      }
      // Through each face's cross product n = e1 × e2: ∂/∂e1 = e2 × g, ∂/∂e2 = g × e1.
      std::vector<double> acc(static_cast<size_t>(3 * n), 0.0);
      const scalar_t* Vp = V.data_ptr<scalar_t>();
      const int64_t* Fp = F.data_ptr<int64_t>();
      for (int64_t f = 0; f < F.size(0); ++f) {
        const int64_t* t = Fp + 3 * f;
        double e1[3], e2[3], gn[3], g1[3], g2[3];
        edges_of(Vp, t, e1, e2);
        for (int c = 0; c < 3; ++c) gn[c] = gs[3 * t[0] + c] + gs[3 * t[1] + c] + gs[3 * t[2] + c];
        cross(e2, gn, g1);
        cross(gn, e1, g2);
        for (int c = 0; c < 3; ++c) {
          acc[3 * t[0] + c] -= g1[c] + g2[c];
          acc[3 * t[1] + c] += g1[c];
          acc[3 * t[2] + c] += g2[c];
        }
      }
      scalar_t* o = gV.data_ptr<scalar_t>();
      for (int64_t i = 0; i < 3 * n; ++i) o[i] = static_cast<scalar_t>(acc[static_cast<size_t>(i)]);
    });
    return {gV, at::Tensor()};
  }
};

}  // namespace

at::Tensor vertex_normals(const at::Tensor& V, const at::Tensor& F, RenderBackend backend) {
  detail::check_shape("vertex_normals", "V", V, {-1, 3}, "[n, 3]");
  detail::check_floating("vertex_normals", "V", V);
  detail::check_shape("vertex_normals", "F", F, {-1, 3}, "[m, 3]");
  const bool tensor = detail::use_tensor_backend(backend, V.device().is_cpu(), "vertex_normals", V.device().str());
  const at::Tensor F64 = F.to(V.device(), at::kLong).contiguous();
  if (F64.numel() > 0) {
    const int64_t lo = F64.min().item<int64_t>(), hi = F64.max().item<int64_t>();
    DRAGD3D_CHECK(lo >= 0 && hi < V.size(0), "vertex_normals: F indexes vertex {} but V has {} rows",
                  lo < 0 ? lo : hi, V.size(0));
  }
  if (tensor) return detail::vertex_normals_tensor(V.contiguous(), F64);
  return VertexNormalsFunction::apply(V.contiguous(), F64);
}

}  // namespace dragd3d
