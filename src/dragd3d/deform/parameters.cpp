#include "dragd3d/deform/parameters.h"

#include <ATen/Parallel.h>
#include <torch/torch.h>

#include <Eigen/Core>

#include "dragd3d/core/check.h"
#include "dragd3d/deform/rotation6d.h"

namespace dragd3d {

using torch::autograd::AutogradContext;
using torch::autograd::tensor_list;
using Mat3 = Eigen::Matrix3d;
using RowMat3 = Eigen::Matrix<double, 3, 3, Eigen::RowMajor>;

Parameterisation parse_parameterisation(const std::string& name) {
  if (name == "rotation_stretch") return Parameterisation::RotationStretch;
  if (name == "free") return Parameterisation::Free;
  if (name == "vertex") return Parameterisation::Vertex;
  throw InvalidInput(
      fmt::format("parameterisation = \"{}\": expected \"rotation_stretch\", \"free\" or \"vertex\"", name));
}

std::string to_string(Parameterisation p) {
  switch (p) {
    case Parameterisation::Free: return "free";
    case Parameterisation::Vertex: return "vertex";
    case Parameterisation::RotationStretch: break;
  }
  return "rotation_stretch";
}

DeformParameters identity_parameters(int64_t m, Parameterisation kind, bool with_translation) {
  const auto opts = torch::TensorOptions().dtype(torch::kFloat64);
  DeformParameters p;
  p.kind = kind;
  if (kind == Parameterisation::RotationStretch) {
    p.rotation = torch::tensor(std::vector<double>(kIdentityRotation6d, kIdentityRotation6d + 6), opts)
                     .repeat({m, 1})
                     .contiguous()
                     .set_requires_grad(true);
    p.stretch = torch::tensor(std::vector<double>(kIdentityStretch6d, kIdentityStretch6d + 6), opts)
                    .repeat({m, 1})
                    .contiguous()
                    .set_requires_grad(true);
  } else if (kind == Parameterisation::Free) {
    p.free = torch::eye(3, opts).reshape({1, 9}).repeat({m, 1}).contiguous().set_requires_grad(true);
  } else {
    p.displacement = torch::zeros({m, 3}, opts).set_requires_grad(true);
    return p;  // a displacement per vertex holds any translation
  }
  if (with_translation) p.translation = torch::zeros({3}, opts).set_requires_grad(true);
  return p;
}

namespace {

void check_cpu_f64(const at::Tensor& t, const char* fn, const char* arg, int64_t rows, int64_t cols) {
  DRAGD3D_CHECK(t.defined(), "{}: {} is undefined", fn, arg);
  DRAGD3D_CHECK(t.device().is_cpu() && t.scalar_type() == at::kDouble,
                "{}: {} must be a CPU float64 tensor, got {} {}", fn, arg, t.device().str(),
                c10::toString(t.scalar_type()));
  DRAGD3D_CHECK(t.dim() == 2 && t.size(0) == rows && t.size(1) == cols, "{}: {} must have shape [{}, {}], got {}",
                fn, arg, rows, cols, fmt::format("{}", fmt::join(t.sizes(), ", ")));
}

void check_jacobians(const at::Tensor& J, const char* fn) {
  DRAGD3D_CHECK(J.defined() && J.device().is_cpu() && J.scalar_type() == at::kDouble && J.dim() == 3 &&
                    J.size(1) == 3 && J.size(2) == 3,
                "{}: J must be a CPU float64 tensor of shape [m, 3, 3]", fn);
}

constexpr int64_t kFaceGrain = 256;

// Per face, the forward keeps what the backward needs: the 6-D frame's cache (R, |a|, |x × b|)
// and P = S·J, so the backward rebuilds neither (no square roots or divisions twice).
constexpr int kCache = kRotation6dCacheSize + 9;

class DeformedJacobiansFn : public torch::autograd::Function<DeformedJacobiansFn> {
 public:
  static at::Tensor forward(AutogradContext* ctx, const at::Tensor& r6, const at::Tensor& s6, const at::Tensor& J) {
    const at::Tensor rc = r6.contiguous(), sc = s6.contiguous(), Jc = J.contiguous();
    const int64_t m = rc.size(0);
    at::Tensor M = torch::empty({m, 3, 3}, rc.options());
    at::Tensor cache = torch::empty({m, kCache}, rc.options());
    const double* r = rc.data_ptr<double>();
    const double* s = sc.data_ptr<double>();
    const double* j = Jc.data_ptr<double>();
    double* out = M.data_ptr<double>();
    double* pc = cache.data_ptr<double>();
    at::parallel_for(0, m, kFaceGrain, [&](int64_t b, int64_t e) {
      for (int64_t i = b; i < e; ++i) {
        double* ci = pc + kCache * i;
        const Mat3 R = rotation_from_6d(r + 6 * i, ci);
        const Mat3 S = stretch_from_6d(s + 6 * i);
        Eigen::Map<const RowMat3> Ji(j + 9 * i);
        Eigen::Map<Mat3> Pi(ci + kRotation6dCacheSize);  // column-major, as the Mat3 it replaces
        Pi = S * Ji;
        Eigen::Map<RowMat3> Mi(out + 9 * i);
        Mi.noalias() = R * Pi;
      }
    });
    ctx->save_for_backward({rc, Jc, cache});
    return M;
  }

  static tensor_list backward(AutogradContext* ctx, tensor_list grads) {
    const auto saved = ctx->get_saved_variables();
    const at::Tensor& rc = saved[0];
    const at::Tensor& Jc = saved[1];
    const at::Tensor& cache = saved[2];
    if (!grads[0].defined()) return {torch::zeros_like(rc), torch::zeros_like(rc), at::Tensor()};
    const at::Tensor gM = grads[0].contiguous();
    const int64_t m = rc.size(0);
    at::Tensor gr = torch::empty_like(rc), gs = torch::empty_like(rc);
    const double* r = rc.data_ptr<double>();
    const double* j = Jc.data_ptr<double>();
    const double* pc = cache.data_ptr<double>();
    const double* g = gM.data_ptr<double>();
    double* pgr = gr.data_ptr<double>();
    double* pgs = gs.data_ptr<double>();
    at::parallel_for(0, m, kFaceGrain, [&](int64_t b, int64_t e) {
      for (int64_t i = b; i < e; ++i) {
        const double* ci = pc + kCache * i;
        Eigen::Map<const Mat3> R(ci);
        Eigen::Map<const Mat3> P(ci + kRotation6dCacheSize);
        Eigen::Map<const RowMat3> Ji(j + 9 * i);
        Eigen::Map<const RowMat3> Gi(g + 9 * i);
        const Mat3 GR = Gi * P.transpose();
        const Mat3 GP = R.transpose() * Gi;
        const Mat3 GS = GP * Ji.transpose();
        rotation_from_6d_backward_cached(r + 6 * i, ci, GR, pgr + 6 * i);
        stretch_from_6d_backward(GS, pgs + 6 * i);
      }
    });
    return {gr, gs, at::Tensor()};
  }
};

class DeformedJacobiansFreeFn : public torch::autograd::Function<DeformedJacobiansFreeFn> {
 public:
  static at::Tensor forward(AutogradContext* ctx, const at::Tensor& T, const at::Tensor& J) {
    const at::Tensor Tc = T.contiguous(), Jc = J.contiguous();
    const int64_t m = Tc.size(0);
    at::Tensor M = torch::empty({m, 3, 3}, Tc.options());
    const double* t = Tc.data_ptr<double>();
    const double* j = Jc.data_ptr<double>();
    double* out = M.data_ptr<double>();
    at::parallel_for(0, m, kFaceGrain, [&](int64_t b, int64_t e) {
      for (int64_t i = b; i < e; ++i) {
        Eigen::Map<RowMat3>(out + 9 * i).noalias() =
            Eigen::Map<const RowMat3>(t + 9 * i) * Eigen::Map<const RowMat3>(j + 9 * i);
      }
    });
    ctx->save_for_backward({Jc});
    return M;
  }

  static tensor_list backward(AutogradContext* ctx, tensor_list grads) {
    const at::Tensor Jc = ctx->get_saved_variables()[0];
    const int64_t m = Jc.size(0);
    if (!grads[0].defined()) return {torch::zeros({m, 9}, Jc.options()), at::Tensor()};
    const at::Tensor gM = grads[0].contiguous();
    at::Tensor gT = torch::empty({m, 9}, gM.options());
    const double* j = Jc.data_ptr<double>();
    const double* g = gM.data_ptr<double>();
    double* out = gT.data_ptr<double>();
    at::parallel_for(0, m, kFaceGrain, [&](int64_t b, int64_t e) {
      for (int64_t i = b; i < e; ++i) {
        Eigen::Map<RowMat3>(out + 9 * i).noalias() =
            Eigen::Map<const RowMat3>(g + 9 * i) * Eigen::Map<const RowMat3>(j + 9 * i).transpose();
      }
    });
    return {gT, at::Tensor()};
  }
};

}  // namespace

at::Tensor deformed_jacobians(const at::Tensor& rotation, const at::Tensor& stretch, const at::Tensor& J) {
  check_jacobians(J, "deformed_jacobians");
  check_cpu_f64(rotation, "deformed_jacobians", "rotation", J.size(0), 6);
  check_cpu_f64(stretch, "deformed_jacobians", "stretch", J.size(0), 6);
  return DeformedJacobiansFn::apply(rotation, stretch, J);
}

at::Tensor deformed_jacobians_free(const at::Tensor& T, const at::Tensor& J) {
  check_jacobians(J, "deformed_jacobians_free");
  check_cpu_f64(T, "deformed_jacobians_free", "T", J.size(0), 9);
  return DeformedJacobiansFreeFn::apply(T, J);
}

at::Tensor deformed_jacobians(const DeformParameters& p, const at::Tensor& J) {
  DRAGD3D_CHECK(p.kind != Parameterisation::Vertex, "deformed_jacobians: the vertex parameterisation has no Jacobians");
  return p.kind == Parameterisation::Free ? deformed_jacobians_free(p.free, J)
                                          : deformed_jacobians(p.rotation, p.stretch, J);
}

at::Tensor rotation_matrices(const at::Tensor& rotation) {
  const at::Tensor r = rotation.detach().to(torch::kCPU, torch::kFloat64).contiguous();
  DRAGD3D_CHECK(r.dim() == 2 && r.size(1) == 6, "rotation_matrices: expected [m, 6]");
  const int64_t m = r.size(0);
  at::Tensor out = torch::empty({m, 3, 3}, r.options());
  const double* pr = r.data_ptr<double>();
  double* po = out.data_ptr<double>();
  for (int64_t i = 0; i < m; ++i) Eigen::Map<RowMat3>(po + 9 * i) = rotation_from_6d(pr + 6 * i);
  return out;
}

at::Tensor stretch_matrices(const at::Tensor& stretch) {
  const at::Tensor s = stretch.detach().to(torch::kCPU, torch::kFloat64).contiguous();
  DRAGD3D_CHECK(s.dim() == 2 && s.size(1) == 6, "stretch_matrices: expected [m, 6]");
  const int64_t m = s.size(0);
  at::Tensor out = torch::empty({m, 3, 3}, s.options());
  const double* ps = s.data_ptr<double>();
  double* po = out.data_ptr<double>();
  for (int64_t i = 0; i < m; ++i) Eigen::Map<RowMat3>(po + 9 * i) = stretch_from_6d(ps + 6 * i);
  return out;
}

}  // namespace dragd3d
