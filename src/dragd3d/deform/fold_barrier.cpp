#include "dragd3d/deform/fold_barrier.h"

#include <ATen/Parallel.h>
#include <torch/torch.h>

#include <Eigen/Geometry>
#include <cmath>
#include <vector>

#include "dragd3d/core/check.h"
#include "dragd3d/deform/losses.h"

namespace dragd3d {

using torch::autograd::AutogradContext;
using torch::autograd::tensor_list;

namespace {

const auto kF64 = torch::TensorOptions().dtype(torch::kFloat64);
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
  solved_normals(rest.data());  // unit normals and lengths of the rest pose
  weight_.resize(m);
  double total = 0;
  for (int64_t i = 0; i < m; ++i) {
    const double a2 = length_[i];
    DRAGD3D_CHECK(a2 > 0 && std::isfinite(a2), "fold guard: region face {} has zero area", i);
    for (int q = 0; q < 3; ++q) rest_normal_[3 * i + q] = normals_[3 * i + q];
    inv_area2_[i] = 1 / a2;
    weight_[i] = a2;
    total += a2;
  }
  for (double& w : weight_) w /= total;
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

void FoldBarrier::solved_normals(const double* v) const {
  const int64_t m = num_faces();
  normals_.resize(3 * m);
  length_.resize(m);
  c_.resize(m);
  double* N = normals_.data();
  const double* fx = fixed_.data();
  const int64_t n = n_;
  auto point = [&](int64_t i) { return Eigen::Map<const Eigen::Vector3d>(i < n ? v + 3 * i : fx + 3 * (i - n)); };
  at::parallel_for(0, m, 2048, [&](int64_t begin, int64_t end) {
    for (int64_t i = begin; i < end; ++i) {
      const int64_t* f = faces_.data() + 3 * i;
      const Eigen::Vector3d q0 = point(f[0]);
      const Eigen::Vector3d Ni = (point(f[1]) - q0).cross(point(f[2]) - q0);
      const double l = Ni.norm();
      length_[i] = l;
      c_[i] = Ni.dot(Eigen::Map<const Eigen::Vector3d>(rest_normal_.data() + 3 * i)) * inv_area2_[i];
      Eigen::Map<Eigen::Vector3d>(N + 3 * i) = l > 0 ? Eigen::Vector3d(Ni / l) : Eigen::Vector3d::Zero();
    }
  });
}

at::Tensor FoldBarrier::orientation(const at::Tensor& Vin) const {
  check_vertices(Vin, n_);
  const at::Tensor V = Vin.detach().contiguous();
  solved_normals(data_of(V));
  return torch::tensor(c_, kF64);
}

at::Tensor FoldBarrier::loss(const at::Tensor& Vin, FoldStats* stats) const {
  check_vertices(Vin, n_);
  const at::Tensor V = Vin.detach().contiguous();
  solved_normals(data_of(V));
  const int64_t m = num_faces(), E = static_cast<int64_t>(pair_eps_.size());
  auto unit = [&](int64_t i) { return Eigen::Map<const Eigen::Vector3d>(normals_.data() + 3 * i); };
  FoldStats st;
  double value = 0;
  std::vector<int64_t> active_faces;
  const std::vector<double>& c = c_;
  for (int64_t i = 0; i < m; ++i) {
    st.min_c = std::min(st.min_c, c[i]);
    if (c[i] <= 0) ++st.folded_faces;
    if (c[i] < 0) ++st.flipped_faces;
    if (c[i] < epsilon_) {
      active_faces.push_back(i);
      value += weight_[i] * fold_barrier_value(c[i], epsilon_);
    }
  }
  // Creases: k_e of every pair (in parallel), then the few inside their barrier.
  std::vector<double>& k = k_;
  k.resize(E);
  at::parallel_for(0, E, 4096, [&](int64_t begin, int64_t end) {
    for (int64_t e = begin; e < end; ++e) {
      const int64_t i = pairs_[2 * e], j = pairs_[2 * e + 1];
      // A collapsed face (zero normal) has no crease: the face term's business.
      k[e] = length_[i] > 0 && length_[j] > 0 ? 0.5 * (1 + unit(i).dot(unit(j))) : 1.0;
    }
  });
  std::vector<int64_t> active_pairs;
  for (int64_t e = 0; e < E; ++e)
    if (k[e] < pair_eps_[e]) {
      active_pairs.push_back(e);
      value += pair_weight_[e] * fold_barrier_value(k[e], pair_eps_[e]);
    }
  st.active_faces = static_cast<int>(active_faces.size());
  st.active_creases = static_cast<int>(active_pairs.size());
  if (stats) *stats = st;
  if (active_faces.empty() && active_pairs.empty()) return torch::zeros({}, kF64);  // inert: no node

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
    grad(i) += weight_[i] * fold_barrier_derivative(c[i], epsilon_) * inv_area2_[i] *
               Eigen::Map<const Eigen::Vector3d>(rest_normal_.data() + 3 * i);
  for (int64_t e : active_pairs) {
    const int64_t i = pairs_[2 * e], j = pairs_[2 * e + 1];
    const double li = length_[i], lj = length_[j];
    const Eigen::Vector3d ni = unit(i), nj = unit(j);
    const double w = pair_weight_[e] * fold_barrier_derivative(k[e], pair_eps_[e]) * 0.5;
    // ∂k/∂N_i = (I − n_i n_iᵀ) n_j / (2|N_i|)
    grad(i) += w * (nj - ni.dot(nj) * ni) / li;
    grad(j) += w * (ni - ni.dot(nj) * nj) / lj;
  }
  for (int64_t i : touched) slot[i] = -1;
  const int64_t t = static_cast<int64_t>(touched.size());
  at::Tensor corners = torch::empty({t, 3}, torch::TensorOptions().dtype(torch::kInt64));
  at::Tensor gN = torch::empty({t, 3}, kF64);
  for (int64_t r = 0; r < t; ++r)
    for (int q = 0; q < 3; ++q) {
      corners.data_ptr<int64_t>()[3 * r + q] = faces_[3 * touched[r] + q];
      gN.data_ptr<double>()[3 * r + q] = g[r][q];
    }
  const at::Tensor fixed = torch::from_blob(const_cast<double*>(fixed_.data()),
                                            {static_cast<int64_t>(fixed_.size() / 3), 3}, kF64)
                               .clone();
  return FoldBarrierFn::apply(Vin, torch::full({}, value, kF64), corners, gN, fixed);
}

}  // namespace dragd3d
