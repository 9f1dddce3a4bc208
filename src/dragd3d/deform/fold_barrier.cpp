#include "dragd3d/deform/fold_barrier.h"

#include <ATen/Parallel.h>
#include <torch/torch.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <functional>
#include <vector>

#include "dragd3d/core/check.h"
#include "dragd3d/deform/losses.h"

namespace dragd3d {

using torch::autograd::AutogradContext;
using torch::autograd::tensor_list;

namespace {

const auto kF64Options = torch::TensorOptions().dtype(torch::kFloat64);
constexpr double kContinuation = 1e-3;  // c_lo = ε·kContinuation

double log_barrier(double c, double e) {
  const double d = (c - e) / e;
  return -d * d * std::log(c / e);
}
double log_barrier_d1(double c, double e) { return -(2 * (c - e) * std::log(c / e) + (c - e) * (c - e) / c) / (e * e); }
double log_barrier_d2(double c, double e) {
  return -(2 * std::log(c / e) + 4 * (c - e) / c - (c - e) * (c - e) / (c * c)) / (e * e);
}

// Backward of N_i·g_i summed over the saved faces: ∂/∂q1 = e2 × g, ∂/∂q2 = g × e1, ∂/∂q0 = −both,
// where g_i = ∂L_fold/∂N_i was computed in the forward. Fixed corners (index ≥ n) get nothing.
class FoldBarrierFn : public torch::autograd::Function<FoldBarrierFn> {
 public:
  static at::Tensor forward(AutogradContext* ctx, const at::Tensor& V, const at::Tensor& value,
                            const at::Tensor& corners, const at::Tensor& gN, const at::Tensor& fixed) {
    ctx->save_for_backward({V, corners, gN, fixed});
    return value.clone();
  }

  static tensor_list backward(AutogradContext* ctx, tensor_list grads) {
    const auto s = ctx->get_saved_variables();
    const at::Tensor V = s[0].contiguous();
    at::Tensor gV = torch::zeros_like(V);
    if (grads[0].defined()) {
      const double go = grads[0].item<double>();
      const int64_t n = V.size(0);
      const double* v = V.data_ptr<double>();
      const double* fx = s[3].data_ptr<double>();
      const int64_t* c = s[1].data_ptr<int64_t>();
      const double* g = s[2].data_ptr<double>();
      double* out = gV.data_ptr<double>();
      auto point = [&](int64_t i) { return Eigen::Map<const Eigen::Vector3d>(i < n ? v + 3 * i : fx + 3 * (i - n)); };
      for (int64_t k = 0; k < s[1].size(0); ++k) {
        const int64_t* ck = c + 3 * k;
        const Eigen::Vector3d gk = go * Eigen::Map<const Eigen::Vector3d>(g + 3 * k);
        const Eigen::Vector3d e1 = point(ck[1]) - point(ck[0]), e2 = point(ck[2]) - point(ck[0]);
        const Eigen::Vector3d g1 = e2.cross(gk), g2 = gk.cross(e1);
        if (ck[1] < n) Eigen::Map<Eigen::Vector3d>(out + 3 * ck[1]) += g1;
        if (ck[2] < n) Eigen::Map<Eigen::Vector3d>(out + 3 * ck[2]) += g2;
        if (ck[0] < n) Eigen::Map<Eigen::Vector3d>(out + 3 * ck[0]) -= g1 + g2;
      }
    }
    return {gV, at::Tensor(), at::Tensor(), at::Tensor(), at::Tensor()};
  }
};

const double* data_of(const at::Tensor& V) { return V.data_ptr<double>(); }

void check_vertices(const at::Tensor& V, int64_t n) {
  DRAGD3D_CHECK(V.defined() && V.device().is_cpu() && V.scalar_type() == at::kDouble && V.dim() == 2 &&
                    V.size(0) == n && V.size(1) == 3,
                "fold_barrier: V must be a CPU float64 tensor of shape [{}, 3]", n);
}

}  // namespace

double fold_barrier_value(double c, double e) {
  if (c >= e) return 0;
  const double lo = e * kContinuation;
  if (c > lo) return log_barrier(c, e);
  const double d = c - lo;
  return log_barrier(lo, e) + log_barrier_d1(lo, e) * d + 0.5 * log_barrier_d2(lo, e) * d * d;
}

double fold_barrier_derivative(double c, double e) {
  if (c >= e) return 0;
  const double lo = e * kContinuation;
  if (c > lo) return log_barrier_d1(c, e);
  return log_barrier_d1(lo, e) + log_barrier_d2(lo, e) * (c - lo);
}

FoldBarrier::FoldBarrier(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F, const Eigen::MatrixXi& collar,
                         const Eigen::MatrixXd& fixed, double epsilon, double crease_epsilon)
    : n_(V.rows()), epsilon_(epsilon) {
  DRAGD3D_CHECK(epsilon > 0 && epsilon < 1, "fold guard: epsilon = {} must be in (0, 1)", epsilon);
  DRAGD3D_CHECK(crease_epsilon > 0 && crease_epsilon < 1, "fold guard: crease epsilon = {} must be in (0, 1)",
                crease_epsilon);
  const int64_t m = F.rows() + collar.rows();
  Eigen::MatrixXi all(m, 3);
  all << F, collar;
  faces_.resize(3 * m);
  fixed_.resize(3 * fixed.rows());
  for (Eigen::Index k = 0; k < fixed.rows(); ++k)
    for (int q = 0; q < 3; ++q) fixed_[3 * k + q] = fixed(k, q);
  std::vector<double> rest(3 * n_);
  for (int64_t i = 0; i < n_; ++i)
    for (int q = 0; q < 3; ++q) rest[3 * i + q] = V(i, q);
  for (int64_t i = 0; i < m; ++i)
    for (int q = 0; q < 3; ++q) {
      const int64_t c = all(i, q);
      DRAGD3D_CHECK(c >= 0 && c < n_ + fixed.rows(), "fold guard: face {} corner {} = {} is out of range", i, q, c);
      faces_[3 * i + q] = c;
    }
  rest_normal_.assign(3 * m, 0.0);
  inv_area2_.assign(m, 0.0);
  solved_normals(rest.data());  // the doubled-area normals of the rest pose
  weight_.resize(m);
  double total = 0;
  for (int64_t i = 0; i < m; ++i) {
    const Eigen::Map<const Eigen::Vector3d> Ni(normals_.data() + 3 * i);
    const double a2 = Ni.norm();
    DRAGD3D_CHECK(a2 > 0 && std::isfinite(a2), "fold guard: region face {} has zero area", i);
    for (int q = 0; q < 3; ++q) rest_normal_[3 * i + q] = Ni[q] / a2;
    inv_area2_[i] = 1 / a2;
    weight_[i] = a2;
    total += a2;
  }
  for (double& w : weight_) w /= total;
  fixed_tensor_ = torch::empty({static_cast<int64_t>(fixed.rows()), 3}, kF64Options);
  std::copy(fixed_.begin(), fixed_.end(), fixed_tensor_.data_ptr<double>());
  const FaceGraph graph = face_graph(all);
  const int64_t E = graph.num_pairs();
  const int64_t* pp = graph.pairs.data_ptr<int64_t>();
  for (int64_t e = 0; e < E; ++e) {
    const int64_t i = pp[2 * e], j = pp[2 * e + 1];
    const double k0 = 0.5 * (1 + Eigen::Map<const Eigen::Vector3d>(rest_normal_.data() + 3 * i)
                                     .dot(Eigen::Map<const Eigen::Vector3d>(rest_normal_.data() + 3 * j)));
    const double eps = std::min(crease_epsilon, 0.5 * k0);
    if (eps <= 0) continue;  // folded shut in the input already
    pairs_.push_back(i);
    pairs_.push_back(j);
    pair_weight_.push_back(0.5 * (weight_[i] + weight_[j]));
    pair_eps_.push_back(eps);
  }
}

FoldBarrier::FaceScan FoldBarrier::solved_normals(const double* v) const {
  const int64_t m = num_faces();
  normals_.resize(3 * m);
  c_.resize(m);
  double* N = normals_.data();
  double* c = c_.data();
  const double* fx = fixed_.data();
  const int64_t n = n_;
  const double eps = epsilon_;
  auto point = [&](int64_t i) { return Eigen::Map<const Eigen::Vector3d>(i < n ? v + 3 * i : fx + 3 * (i - n)); };
  return at::parallel_reduce(
      0, m, 4096, FaceScan{},
      [&](int64_t begin, int64_t end, FaceScan r) {
        for (int64_t i = begin; i < end; ++i) {
          const int64_t* f = faces_.data() + 3 * i;
          const Eigen::Vector3d q0 = point(f[0]);
          const Eigen::Vector3d Ni = (point(f[1]) - q0).cross(point(f[2]) - q0);
          const double ci = Ni.dot(Eigen::Map<const Eigen::Vector3d>(rest_normal_.data() + 3 * i)) * inv_area2_[i];
          c[i] = ci;
          Eigen::Map<Eigen::Vector3d>(N + 3 * i) = Ni;
          r.min_c = std::min(r.min_c, ci);
          r.folded += ci <= 0;
          r.flipped += ci < 0;
          r.active += ci < eps;
        }
        return r;
      },
      [](const FaceScan& a, const FaceScan& b) { return a + b; });
}

at::Tensor FoldBarrier::orientation(const at::Tensor& Vin) const {
  check_vertices(Vin, n_);
  const at::Tensor V = Vin.detach().contiguous();
  solved_normals(data_of(V));
  return torch::tensor(c_, kF64Options);
}

at::Tensor FoldBarrier::loss(const at::Tensor& Vin, FoldStats* stats) const {
  check_vertices(Vin, n_);
  const at::Tensor V = Vin.detach().contiguous();
  const FaceScan scan = solved_normals(data_of(V));
  const int64_t m = num_faces(), E = static_cast<int64_t>(pair_eps_.size());
  auto normal = [&](int64_t i) { return Eigen::Map<const Eigen::Vector3d>(normals_.data() + 3 * i); };
  const std::vector<double>& c = c_;
  const double eps = epsilon_;
  // Creases. k_e < ε_e ≤ 1/2 needs cos(N_i, N_j) < 2ε_e − 1 ≤ 0, so a pair whose normals have a
  // non-negative dot product is outside its barrier: the pass over every pair is one dot product
  // (no square root), and only the pairs turned past 90° are looked at further.
  std::vector<double>& dot = k_;
  dot.resize(E);
  const int64_t turned = at::parallel_reduce(
      0, E, 8192, int64_t{0}, [&](int64_t begin, int64_t end, int64_t r) {
        for (int64_t e = begin; e < end; ++e) {
          dot[e] = normal(pairs_[2 * e]).dot(normal(pairs_[2 * e + 1]));
          r += dot[e] < 0;
        }
        return r;
      },
      std::plus<int64_t>());
  double value = 0;
  std::vector<int64_t> active_faces;
  active_faces.reserve(scan.active);
  if (scan.active > 0)
    for (int64_t i = 0; i < m; ++i)
      if (c[i] < eps) {
        active_faces.push_back(i);
        value += weight_[i] * fold_barrier_value(c[i], eps);
      }
  std::vector<int64_t> active_pairs;  // k_ holds k_e (no longer the dot product) of these
  if (turned > 0)
    for (int64_t e = 0; e < E; ++e) {
      if (dot[e] >= 0) continue;
      const int64_t i = pairs_[2 * e], j = pairs_[2 * e + 1];
      const double k = 0.5 * (1 + dot[e] / (normal(i).norm() * normal(j).norm()));
      if (k < pair_eps_[e]) {
        dot[e] = k;
        active_pairs.push_back(e);
        value += pair_weight_[e] * fold_barrier_value(k, pair_eps_[e]);
      }
    }
  FoldStats st;
  st.min_c = scan.min_c;
  st.folded_faces = scan.folded;
  st.flipped_faces = scan.flipped;
  st.active_faces = scan.active;
  st.active_creases = static_cast<int>(active_pairs.size());
  if (stats) *stats = st;
  if (active_faces.empty() && active_pairs.empty()) return torch::zeros({}, kF64Options);  // inert: no node

  // g_i = ∂L_fold/∂N_i of the faces the active terms touch.
  std::vector<int64_t>& slot = slot_;  // all −1 between evaluations: only touched entries are reset
  slot.resize(m, -1);
  std::vector<int64_t> touched;
  std::vector<Eigen::Vector3d> g;
  auto grad = [&](int64_t i) -> Eigen::Vector3d& {
    if (slot[i] < 0) {
      slot[i] = static_cast<int64_t>(touched.size());
      touched.push_back(i);
      g.emplace_back(Eigen::Vector3d::Zero());
    }
    return g[slot[i]];
  };
  for (int64_t i : active_faces)
    grad(i) += weight_[i] * fold_barrier_derivative(c[i], eps) * inv_area2_[i] *
               Eigen::Map<const Eigen::Vector3d>(rest_normal_.data() + 3 * i);
  for (int64_t e : active_pairs) {
    const int64_t i = pairs_[2 * e], j = pairs_[2 * e + 1];
    const double li = normal(i).norm(), lj = normal(j).norm();
    const Eigen::Vector3d ni = normal(i) / li, nj = normal(j) / lj;
    const double w = pair_weight_[e] * fold_barrier_derivative(k_[e], pair_eps_[e]) * 0.5;
    // ∂k/∂N_i = (I − n_i n_iᵀ) n_j / (2|N_i|)
    grad(i) += w * (nj - ni.dot(nj) * ni) / li;
    grad(j) += w * (ni - ni.dot(nj) * nj) / lj;
  }
  for (int64_t i : touched) slot[i] = -1;
  const int64_t t = static_cast<int64_t>(touched.size());
  at::Tensor corners = torch::empty({t, 3}, torch::TensorOptions().dtype(torch::kInt64));
  at::Tensor gN = torch::empty({t, 3}, kF64Options);
  for (int64_t r = 0; r < t; ++r)
    for (int q = 0; q < 3; ++q) {
      corners.data_ptr<int64_t>()[3 * r + q] = faces_[3 * touched[r] + q];
      gN.data_ptr<double>()[3 * r + q] = g[r][q];
    }
  return FoldBarrierFn::apply(Vin, torch::full({}, value, kF64Options), corners, gN, fixed_tensor_);
}

}  // namespace dragd3d
