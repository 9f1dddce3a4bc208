#include "dragd3d/deform/losses.h"

#include <ATen/Parallel.h>
#include <torch/torch.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <utility>
#include <vector>

#include "dragd3d/core/check.h"

namespace dragd3d {

using torch::autograd::AutogradContext;
using torch::autograd::tensor_list;

RegNorm parse_reg_norm(const std::string& name, const std::string& field) {
  if (name == "l2") return RegNorm::L2;
  if (name == "squared") return RegNorm::Squared;
  throw InvalidInput(fmt::format("{} = \"{}\": expected \"l2\" or \"squared\"", field, name));
}

std::string to_string(RegNorm norm) { return norm == RegNorm::Squared ? "squared" : "l2"; }

int64_t FaceGraph::num_pairs() const { return pairs.defined() ? pairs.size(0) : 0; }

FaceGraph face_graph(const Eigen::MatrixXi& F) {
  const int64_t m = F.rows();
  // (min vertex, max vertex, face) per edge, sorted: faces sharing an edge become adjacent.
  std::vector<std::tuple<int, int, int>> edges;
  edges.reserve(3 * m);
  for (int64_t f = 0; f < m; ++f)
    for (int k = 0; k < 3; ++k) {
      const int u = F(f, k), v = F(f, (k + 1) % 3);
      edges.emplace_back(std::min(u, v), std::max(u, v), static_cast<int>(f));
    }
  std::sort(edges.begin(), edges.end());
  std::vector<std::pair<int64_t, int64_t>> pairs;
  for (size_t s = 0; s < edges.size();) {
    size_t e = s;
    while (e < edges.size() && std::get<0>(edges[e]) == std::get<0>(edges[s]) &&
           std::get<1>(edges[e]) == std::get<1>(edges[s]))
      ++e;
    for (size_t i = s; i < e; ++i)
      for (size_t j = i + 1; j < e; ++j) {
        const int fi = std::get<2>(edges[i]), fj = std::get<2>(edges[j]);
        if (fi != fj) pairs.emplace_back(std::min(fi, fj), std::max(fi, fj));
      }
    s = e;
  }
  std::sort(pairs.begin(), pairs.end());
  pairs.erase(std::unique(pairs.begin(), pairs.end()), pairs.end());
  const int64_t E = static_cast<int64_t>(pairs.size());
  const auto i64 = torch::TensorOptions().dtype(torch::kInt64);
  FaceGraph g;
  g.num_faces = m;
  g.pairs = torch::empty({E, 2}, i64);
  g.offsets = torch::zeros({m + 1}, i64);
  g.incidence = torch::empty({2 * E}, i64);
  auto* pp = g.pairs.data_ptr<int64_t>();
  auto* off = g.offsets.data_ptr<int64_t>();
  auto* inc = g.incidence.data_ptr<int64_t>();
  for (int64_t e = 0; e < E; ++e) {
    pp[2 * e] = pairs[e].first;
    pp[2 * e + 1] = pairs[e].second;
    ++off[pairs[e].first + 1];
    ++off[pairs[e].second + 1];
  }
  for (int64_t f = 0; f < m; ++f) off[f + 1] += off[f];
  std::vector<int64_t> fill(off, off + m);
  for (int64_t e = 0; e < E; ++e) {
    inc[fill[pairs[e].first]++] = e + 1;
    inc[fill[pairs[e].second]++] = -(e + 1);
  }
  return g;
}

namespace {

constexpr int64_t kLossGrain = 512;

// n(d) and dn/dd·w for one difference vector of K entries (K fixed at compile time for 6 and 9).
template <int K>
inline double norm_and_grad(const double* d, double w, bool squared, double* g) {
  double s = 0;
  for (int t = 0; t < K; ++t) s += d[t] * d[t];
  if (squared) {
    for (int t = 0; t < K; ++t) g[t] = 2 * w * d[t];
    return w * s;
  }
  const double n = std::sqrt(s);
  const double scale = n > 0 ? w / n : 0.0;  // torch.norm's subgradient 0 at 0
  for (int t = 0; t < K; ++t) g[t] = scale * d[t];
  return w * n;
}

// The forward pass also stores each term's derivative (per edge and per face), so the backward
// pass is one gather per face over its CSR edges: no second pass of square roots.
template <int K>
double difference_norm_forward(const double* p, int64_t m, const int64_t* pp, int64_t E, const double* w,
                               const double* r, const double* u, bool squared, double* edge_grad, double* face_grad) {
  std::vector<double> val(std::max(E, m));
  double total = 0;
  if (w) {
    at::parallel_for(0, E, kLossGrain, [&](int64_t b, int64_t e) {
      double d[K];
      for (int64_t i = b; i < e; ++i) {
        const double* a = p + K * pp[2 * i];
        const double* c = p + K * pp[2 * i + 1];
        for (int t = 0; t < K; ++t) d[t] = a[t] - c[t];
        val[i] = norm_and_grad<K>(d, w[i], squared, edge_grad + K * i);
      }
    });
    for (int64_t i = 0; i < E; ++i) total += val[i];  // fixed order: reproducible
  }
  if (u) {
    at::parallel_for(0, m, kLossGrain, [&](int64_t b, int64_t e) {
      double d[K];
      for (int64_t i = b; i < e; ++i) {
        if (u[i] == 0) {
          val[i] = 0;
          for (int t = 0; t < K; ++t) face_grad[K * i + t] = 0;
          continue;
        }
        for (int t = 0; t < K; ++t) d[t] = p[K * i + t] - r[t];
        val[i] = norm_and_grad<K>(d, u[i], squared, face_grad + K * i);
      }
    });
    for (int64_t i = 0; i < m; ++i) total += val[i];
  }
  return total;
}

template <int K>
void difference_norm_backward(double go, int64_t m, const int64_t* off, const int64_t* inc, const double* edge_grad,
                              const double* face_grad, double* g) {
  at::parallel_for(0, m, kLossGrain, [&](int64_t b, int64_t e) {
    for (int64_t i = b; i < e; ++i) {
      double acc[K];
      for (int t = 0; t < K; ++t) acc[t] = face_grad ? face_grad[K * i + t] : 0.0;
      if (edge_grad)
        for (int64_t q = off[i]; q < off[i + 1]; ++q) {
          const int64_t code = inc[q];
          const double* ge = edge_grad + K * ((code > 0 ? code : -code) - 1);
          if (code > 0)
            for (int t = 0; t < K; ++t) acc[t] += ge[t];
          else
            for (int t = 0; t < K; ++t) acc[t] -= ge[t];
        }
      for (int t = 0; t < K; ++t) g[K * i + t] = go * acc[t];
    }
  });
}

class DifferenceNormLossFn : public torch::autograd::Function<DifferenceNormLossFn> {
 public:
  static at::Tensor forward(AutogradContext* ctx, const at::Tensor& P, const at::Tensor& pairs,
                            const at::Tensor& offsets, const at::Tensor& incidence, const at::Tensor& pair_w,
                            const at::Tensor& ref, const at::Tensor& face_w, bool squared) {
    const at::Tensor Pc = P.contiguous();
    const int64_t m = Pc.size(0), k = Pc.size(1), E = pairs.size(0);
    const bool has_pairs = pair_w.numel() > 0, has_faces = face_w.numel() > 0;
    at::Tensor edge_grad = has_pairs ? torch::empty({E, k}, Pc.options()) : torch::empty({0}, Pc.options());
    at::Tensor face_grad = has_faces ? torch::empty({m, k}, Pc.options()) : torch::empty({0}, Pc.options());
    const double* p = Pc.data_ptr<double>();
    const int64_t* pp = has_pairs ? pairs.data_ptr<int64_t>() : nullptr;
    const double* w = has_pairs ? pair_w.data_ptr<double>() : nullptr;
    const double* r = has_faces ? ref.data_ptr<double>() : nullptr;
    const double* u = has_faces ? face_w.data_ptr<double>() : nullptr;
    double* eg = has_pairs ? edge_grad.data_ptr<double>() : nullptr;
    double* fg = has_faces ? face_grad.data_ptr<double>() : nullptr;
    double total;
    switch (k) {
      case 6: total = difference_norm_forward<6>(p, m, pp, E, w, r, u, squared, eg, fg); break;
      case 9: total = difference_norm_forward<9>(p, m, pp, E, w, r, u, squared, eg, fg); break;
      case 3: total = difference_norm_forward<3>(p, m, pp, E, w, r, u, squared, eg, fg); break;
      default: throw InvalidInput(fmt::format("difference_norm_loss: P must have 3, 6 or 9 columns, got {}", k));
    }
    ctx->save_for_backward({offsets, incidence, edge_grad, face_grad});
    ctx->saved_data["m"] = m;
    ctx->saved_data["k"] = k;
    return torch::tensor(total, Pc.options());
  }

  static tensor_list backward(AutogradContext* ctx, tensor_list grads) {
    const auto s = ctx->get_saved_variables();
    const at::Tensor &offsets = s[0], &incidence = s[1], &edge_grad = s[2], &face_grad = s[3];
    const int64_t m = ctx->saved_data["m"].toInt(), k = ctx->saved_data["k"].toInt();
    at::Tensor gP = torch::zeros({m, k}, edge_grad.options());
    const double go = grads[0].defined() ? grads[0].item<double>() : 0.0;
    if (go != 0) {
      const int64_t* off = offsets.data_ptr<int64_t>();
      const int64_t* inc = incidence.numel() > 0 ? incidence.data_ptr<int64_t>() : nullptr;
      const double* eg = edge_grad.numel() > 0 ? edge_grad.data_ptr<double>() : nullptr;
      const double* fg = face_grad.numel() > 0 ? face_grad.data_ptr<double>() : nullptr;
      double* g = gP.data_ptr<double>();
      switch (k) {
        case 6: difference_norm_backward<6>(go, m, off, inc, eg, fg, g); break;
        case 9: difference_norm_backward<9>(go, m, off, inc, eg, fg, g); break;
        default: difference_norm_backward<3>(go, m, off, inc, eg, fg, g); break;
      }
    }
    return {gP, at::Tensor(), at::Tensor(), at::Tensor(), at::Tensor(), at::Tensor(), at::Tensor(), at::Tensor()};
  }
};

// Two parameter blocks A, B ([m, K] each) over the same graph in one pass. The stored derivatives
// are [E, 2K] per edge and [m, 2K] per face (A's K values, then B's; zeros for an absent term),
// so the backward is one gather per face over its CSR edges for both blocks. (Storing one scale
// per edge and recomputing the differences in the gather was measured slower: it gathers four
// parameter rows per incidence instead of one contiguous derivative row.) Each block's total is
// accumulated exactly as difference_norm_forward does (edges in order, then faces in order), so
// the pair equals two single calls bit for bit.
struct Block {
  const double* p;  // [m, K]
  const double* w;  // [E] or null
  const double* r;  // [K] or null (with u)
  const double* u;  // [m] or null
};

template <int K>
void pair_forward(const Block& A, const Block& B, int64_t m, const int64_t* pp, int64_t E, bool squared, double* eg,
                  double* fg, double& total_a, double& total_b) {
  constexpr int K2 = 2 * K;
  const int64_t rows = std::max(E, m);
  std::vector<double> va(rows), vb(rows);
  total_a = total_b = 0;
  if (A.w || B.w) {
    at::parallel_for(0, E, kLossGrain, [&](int64_t b, int64_t e) {
      double d[K];
      for (int64_t i = b; i < e; ++i) {
        const int64_t fi = pp[2 * i], fj = pp[2 * i + 1];
        double* g = eg + K2 * i;
        if (A.w) {
          for (int t = 0; t < K; ++t) d[t] = A.p[K * fi + t] - A.p[K * fj + t];
          va[i] = norm_and_grad<K>(d, A.w[i], squared, g);
        } else {
          for (int t = 0; t < K; ++t) g[t] = 0;
        }
        if (B.w) {
          for (int t = 0; t < K; ++t) d[t] = B.p[K * fi + t] - B.p[K * fj + t];
          vb[i] = norm_and_grad<K>(d, B.w[i], squared, g + K);
        } else {
          for (int t = 0; t < K; ++t) g[K + t] = 0;
        }
      }
    });
    if (A.w)
      for (int64_t i = 0; i < E; ++i) total_a += va[i];  // fixed order: reproducible
    if (B.w)
      for (int64_t i = 0; i < E; ++i) total_b += vb[i];
  }
  if (A.u || B.u) {
    at::parallel_for(0, m, kLossGrain, [&](int64_t b, int64_t e) {
      double d[K];
      for (int64_t i = b; i < e; ++i) {
        double* g = fg + K2 * i;
        for (int h = 0; h < 2; ++h) {
          const Block& X = h == 0 ? A : B;
          double& val = h == 0 ? va[i] : vb[i];
          double* gx = g + h * K;
          if (!X.u || X.u[i] == 0) {
            val = 0;
            for (int t = 0; t < K; ++t) gx[t] = 0;
            continue;
          }
          for (int t = 0; t < K; ++t) d[t] = X.p[K * i + t] - X.r[t];
          val = norm_and_grad<K>(d, X.u[i], squared, gx);
        }
      }
    });
    if (A.u)
      for (int64_t i = 0; i < m; ++i) total_a += va[i];
    if (B.u)
      for (int64_t i = 0; i < m; ++i) total_b += vb[i];
  }
}

template <int K>
void pair_backward(double go, int64_t m, const int64_t* off, const int64_t* inc, const double* eg, const double* fg,
                   double* ga, double* gb) {
  constexpr int K2 = 2 * K;
  at::parallel_for(0, m, kLossGrain, [&](int64_t b, int64_t e) {
    for (int64_t i = b; i < e; ++i) {
      double acc[K2];
      for (int t = 0; t < K2; ++t) acc[t] = fg ? fg[K2 * i + t] : 0.0;
      if (eg)
        for (int64_t q = off[i]; q < off[i + 1]; ++q) {
          const int64_t code = inc[q];
          const double* ge = eg + K2 * ((code > 0 ? code : -code) - 1);
          if (code > 0)
            for (int t = 0; t < K2; ++t) acc[t] += ge[t];
          else
            for (int t = 0; t < K2; ++t) acc[t] -= ge[t];
        }
      for (int t = 0; t < K; ++t) {
        ga[K * i + t] = go * acc[t];
        gb[K * i + t] = go * acc[K + t];
      }
    }
  });
}

class DifferenceNormPairFn : public torch::autograd::Function<DifferenceNormPairFn> {
 public:
  static at::Tensor forward(AutogradContext* ctx, const at::Tensor& A, const at::Tensor& B, const at::Tensor& pairs,
                            const at::Tensor& offsets, const at::Tensor& incidence, const at::Tensor& wa,
                            const at::Tensor& ra, const at::Tensor& ua, const at::Tensor& wb, const at::Tensor& rb,
                            const at::Tensor& ub, bool squared) {
    const at::Tensor Ac = A.contiguous(), Bc = B.contiguous();
    const int64_t m = Ac.size(0), k = Ac.size(1), E = pairs.size(0);
    const bool has_pairs = wa.numel() > 0 || wb.numel() > 0, has_faces = ua.numel() > 0 || ub.numel() > 0;
    const at::Tensor none = torch::empty({0}, Ac.options());
    at::Tensor eg = has_pairs ? torch::empty({E, 2 * k}, Ac.options()) : none;
    at::Tensor fg = has_faces ? torch::empty({m, 2 * k}, Ac.options()) : none;
    const Block ba{Ac.data_ptr<double>(), ptr(wa), ptr(ra), ptr(ua)};
    const Block bb{Bc.data_ptr<double>(), ptr(wb), ptr(rb), ptr(ub)};
    const int64_t* pp = has_pairs ? pairs.data_ptr<int64_t>() : nullptr;
    double ta = 0, tb = 0;
    switch (k) {
      case 6: pair_forward<6>(ba, bb, m, pp, E, squared, ptr(eg), ptr(fg), ta, tb); break;
      case 9: pair_forward<9>(ba, bb, m, pp, E, squared, ptr(eg), ptr(fg), ta, tb); break;
      case 3: pair_forward<3>(ba, bb, m, pp, E, squared, ptr(eg), ptr(fg), ta, tb); break;
      default: throw InvalidInput(fmt::format("difference_norm_loss: A and B must have 3, 6 or 9 columns, got {}", k));
    }
    ctx->save_for_backward({offsets, incidence, eg, fg});
    ctx->saved_data["m"] = m;
    ctx->saved_data["k"] = k;
    return torch::tensor(ta + tb, Ac.options());
  }

  static tensor_list backward(AutogradContext* ctx, tensor_list grads) {
    const auto s = ctx->get_saved_variables();
    const at::Tensor &offsets = s[0], &incidence = s[1], &eg = s[2], &fg = s[3];
    const int64_t m = ctx->saved_data["m"].toInt(), k = ctx->saved_data["k"].toInt();
    const auto opts = torch::TensorOptions().dtype(torch::kFloat64);
    const double go = grads[0].defined() ? grads[0].item<double>() : 0.0;
    at::Tensor ga, gb;
    if (go == 0) {
      ga = torch::zeros({m, k}, opts);
      gb = torch::zeros({m, k}, opts);
    } else {
      ga = torch::empty({m, k}, opts);
      gb = torch::empty({m, k}, opts);
      const int64_t* off = offsets.data_ptr<int64_t>();
      const int64_t* inc = incidence.numel() > 0 ? incidence.data_ptr<int64_t>() : nullptr;
      double* pa = ga.data_ptr<double>();
      double* pb = gb.data_ptr<double>();
      switch (k) {
        case 6: pair_backward<6>(go, m, off, inc, ptr(eg), ptr(fg), pa, pb); break;
        case 9: pair_backward<9>(go, m, off, inc, ptr(eg), ptr(fg), pa, pb); break;
        default: pair_backward<3>(go, m, off, inc, ptr(eg), ptr(fg), pa, pb); break;
      }
    }
    tensor_list out(12);
    out[0] = ga;
    out[1] = gb;
    return out;
  }

 private:
  static const double* ptr(const at::Tensor& t) { return t.numel() > 0 ? t.data_ptr<double>() : nullptr; }
  static double* ptr(at::Tensor& t) { return t.numel() > 0 ? t.data_ptr<double>() : nullptr; }
};

class HandlePointsFn : public torch::autograd::Function<HandlePointsFn> {
 public:
  static at::Tensor forward(AutogradContext* ctx, const at::Tensor& V, const at::Tensor& corners,
                            const at::Tensor& bary) {
    const at::Tensor Vc = V.contiguous();
    const int64_t h = corners.size(0);
    at::Tensor out = torch::zeros({h, 3}, Vc.options());
    const double* v = Vc.data_ptr<double>();
    const int64_t* c = corners.data_ptr<int64_t>();
    const double* w = bary.data_ptr<double>();
    double* o = out.data_ptr<double>();
    for (int64_t i = 0; i < h; ++i)
      for (int q = 0; q < 3; ++q)
        for (int t = 0; t < 3; ++t) o[3 * i + t] += w[3 * i + q] * v[3 * c[3 * i + q] + t];
    ctx->save_for_backward({corners, bary});
    ctx->saved_data["n"] = Vc.size(0);
    return out;
  }

  static tensor_list backward(AutogradContext* ctx, tensor_list grads) {
    const auto s = ctx->get_saved_variables();
    const int64_t n = ctx->saved_data["n"].toInt();
    at::Tensor gV = torch::zeros({n, 3}, s[1].options());
    if (grads[0].defined()) {
      const at::Tensor go = grads[0].contiguous();
      const int64_t h = s[0].size(0);
      const int64_t* c = s[0].data_ptr<int64_t>();
      const double* w = s[1].data_ptr<double>();
      const double* g = go.data_ptr<double>();
      double* o = gV.data_ptr<double>();
      for (int64_t i = 0; i < h; ++i)
        for (int q = 0; q < 3; ++q)
          for (int t = 0; t < 3; ++t) o[3 * c[3 * i + q] + t] += w[3 * i + q] * g[3 * i + t];
    }
    return {gV, at::Tensor(), at::Tensor()};
  }
};

void check_f64(const at::Tensor& t, const char* fn, const char* arg) {
  DRAGD3D_CHECK(t.device().is_cpu() && t.scalar_type() == at::kDouble, "{}: {} must be a CPU float64 tensor", fn,
                arg);
}

}  // namespace

namespace {
void check_terms(const at::Tensor& P, const FaceGraph& graph, const at::Tensor& pair_weights,
                 const at::Tensor& reference, const at::Tensor& face_weights, const char* name) {
  const char* fn = "difference_norm_loss";
  DRAGD3D_CHECK(P.defined() && P.dim() == 2 && P.size(0) == graph.num_faces &&
                    (P.size(1) == 3 || P.size(1) == 6 || P.size(1) == 9),
                "{}: {} must have shape [{}, 3|6|9]", fn, name, graph.num_faces);
  check_f64(P, fn, name);
  if (pair_weights.defined()) {
    check_f64(pair_weights, fn, "pair_weights");
    DRAGD3D_CHECK(pair_weights.dim() == 1 && pair_weights.size(0) == graph.num_pairs(),
                  "{}: pair_weights of {} must have shape [{}]", fn, name, graph.num_pairs());
  }
  if (face_weights.defined()) {
    check_f64(face_weights, fn, "face_weights");
    check_f64(reference, fn, "reference");
    DRAGD3D_CHECK(face_weights.dim() == 1 && face_weights.size(0) == graph.num_faces,
                  "{}: face_weights of {} must have shape [{}]", fn, name, graph.num_faces);
    DRAGD3D_CHECK(reference.dim() == 1 && reference.size(0) == P.size(1), "{}: reference of {} must have shape [{}]",
                  fn, name, P.size(1));
  }
}
}  // namespace

at::Tensor difference_norm_loss(const at::Tensor& P, const FaceGraph& graph, const at::Tensor& pair_weights,
                                const at::Tensor& reference, const at::Tensor& face_weights, RegNorm norm) {
  check_terms(P, graph, pair_weights, reference, face_weights, "P");
  // Absent terms travel as empty tensors: autograd functions reject undefined tensor inputs.
  const at::Tensor none = torch::empty({0}, P.options());
  return DifferenceNormLossFn::apply(P, graph.pairs, graph.offsets, graph.incidence,
                                     pair_weights.defined() ? pair_weights.contiguous() : none,
                                     face_weights.defined() ? reference.contiguous() : none,
                                     face_weights.defined() ? face_weights.contiguous() : none,
                                     norm == RegNorm::Squared);
}

at::Tensor difference_norm_loss(const at::Tensor& A, const DifferenceTerms& a, const at::Tensor& B,
                                const DifferenceTerms& b, const FaceGraph& graph, RegNorm norm) {
  check_terms(A, graph, a.pair_weights, a.reference, a.face_weights, "A");
  check_terms(B, graph, b.pair_weights, b.reference, b.face_weights, "B");
  DRAGD3D_CHECK(A.size(1) == B.size(1), "difference_norm_loss: A and B must have the same columns, got {} and {}",
                A.size(1), B.size(1));
  const at::Tensor none = torch::empty({0}, A.options());
  auto pw = [&](const DifferenceTerms& t) { return t.pair_weights.defined() ? t.pair_weights.contiguous() : none; };
  auto ref = [&](const DifferenceTerms& t) { return t.face_weights.defined() ? t.reference.contiguous() : none; };
  auto fw = [&](const DifferenceTerms& t) { return t.face_weights.defined() ? t.face_weights.contiguous() : none; };
  return DifferenceNormPairFn::apply(A, B, graph.pairs, graph.offsets, graph.incidence, pw(a), ref(a), fw(a), pw(b),
                                     ref(b), fw(b), norm == RegNorm::Squared);
}

at::Tensor handle_points(const at::Tensor& V, const at::Tensor& corners, const at::Tensor& barycentric) {
  const char* fn = "handle_points";
  check_f64(V, fn, "V");
  check_f64(barycentric, fn, "barycentric");
  DRAGD3D_CHECK(V.dim() == 2 && V.size(1) == 3, "{}: V must have shape [n, 3]", fn);
  DRAGD3D_CHECK(corners.scalar_type() == at::kLong && corners.dim() == 2 && corners.size(1) == 3,
                "{}: corners must be int64 [h, 3]", fn);
  DRAGD3D_CHECK(barycentric.sizes() == corners.sizes(), "{}: barycentric must have shape [h, 3]", fn);
  const int64_t n = V.size(0);
  const at::Tensor c = corners.contiguous();
  const int64_t* pc = c.data_ptr<int64_t>();
  for (int64_t i = 0; i < c.numel(); ++i)
    DRAGD3D_CHECK(pc[i] >= 0 && pc[i] < n, "{}: corner index {} out of range [0, {})", fn, pc[i], n);
  return HandlePointsFn::apply(V, c, barycentric.contiguous());
}

at::Tensor user_loss(const at::Tensor& points, const at::Tensor& targets) {
  return (points - targets).square().mean();
}

}  // namespace dragd3d
