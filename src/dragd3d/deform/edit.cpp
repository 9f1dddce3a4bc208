#include "dragd3d/deform/edit.h"

#include <torch/torch.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <chrono>
#include <numeric>
#include <utility>

#include "dragd3d/core/check.h"
#include "dragd3d/core/log.h"
#include "dragd3d/core/threads.h"
#include "dragd3d/deform/adan.h"
#include "dragd3d/deform/rotation6d.h"
#include "dragd3d/geometry/operators.h"
#include "dragd3d/geometry/poisson_op.h"
#include "dragd3d/mesh/mesh.h"

namespace dragd3d {

namespace {

const auto kF64 = torch::TensorOptions().dtype(torch::kFloat64);
const auto kI64 = torch::TensorOptions().dtype(torch::kInt64);

at::Tensor to_tensor(const Eigen::MatrixXd& M) {
  at::Tensor t = torch::empty({M.rows(), M.cols()}, kF64);
  auto a = t.accessor<double, 2>();
  for (Eigen::Index i = 0; i < M.rows(); ++i)
    for (Eigen::Index j = 0; j < M.cols(); ++j) a[i][j] = M(i, j);
  return t;
}

Eigen::MatrixXd to_matrix(const at::Tensor& t) {
  const at::Tensor c = t.detach().to(torch::kCPU, torch::kFloat64).contiguous();
  Eigen::MatrixXd M(c.size(0), c.size(1));
  auto a = c.accessor<double, 2>();
  for (Eigen::Index i = 0; i < M.rows(); ++i)
    for (Eigen::Index j = 0; j < M.cols(); ++j) M(i, j) = a[i][j];
  return M;
}

double ms_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

at::Tensor vec_tensor(const std::vector<double>& v) { return torch::tensor(v, kF64); }

// The proximal operator of u·‖x − ref‖ (a row of k numbers) in the metric diag(a):
// argmin_x ½ Σ_j a_j (x_j − y_j)² + u‖x − ref‖. With c = y − ref: x = ref when ‖a∘c‖ ≤ u (the
// kink holds it); else x_j − ref_j = a_j c_j ρ/(a_j ρ + u), where ρ = ‖x − ref‖ is the root of
// Σ_j (a_j c_j/(a_j ρ + u))² = 1 in (0, ‖c‖] (decreasing in ρ; > 1 at 0, < 1 at ‖c‖):
// safeguarded Newton.
void proximal_group(double* x, const double* ref, const double* a, double u, int k) {
  double c[9] = {}, ac2 = 0, c2 = 0;
  for (int j = 0; j < k; ++j) {
    c[j] = x[j] - ref[j];
    ac2 += a[j] * a[j] * c[j] * c[j];
    c2 += c[j] * c[j];
  }
  if (ac2 <= u * u) {
    for (int j = 0; j < k; ++j) x[j] = ref[j];
    return;
  }
  double lo = 0, hi = std::sqrt(c2), rho = hi;
  for (int it = 0; it < 100; ++it) {
    double h = 0, dh = 0;
    for (int j = 0; j < k; ++j) {
      const double q = a[j] * rho + u, t = a[j] * c[j] / q;
      h += t * t;
      dh -= 2 * t * t * a[j] / q;
    }
    if (h > 1) lo = rho;
    else hi = rho;
    double next = rho - (h - 1) / dh;
    if (!(next > lo && next < hi)) next = 0.5 * (lo + hi);
    if (std::abs(next - rho) <= 1e-15 * hi) {
      rho = next;
      break;
    }
    rho = next;
  }
  for (int j = 0; j < k; ++j) x[j] = ref[j] + a[j] * c[j] * rho / (a[j] * rho + u);
}

}  // namespace

Optimiser parse_optimiser(const std::string& name, const std::string& field) {
  if (name == "adan_prox") return Optimiser::AdanProx;
  if (name == "adan") return Optimiser::Adan;
  throw InvalidInput(fmt::format("{} = \"{}\": expected \"adan_prox\" or \"adan\"", field, name));
}

std::string to_string(Optimiser optimiser) { return optimiser == Optimiser::Adan ? "adan" : "adan_prox"; }

Edit::~Edit() = default;

Edit::Edit(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F, EditSettings settings)
    : settings_(std::move(settings)), V_input_(V), F_input_(F) {
  const auto t_start = std::chrono::steady_clock::now();
  auto t_stage = t_start;
  const EditSettings& s = settings_;
  DRAGD3D_CHECK(V.rows() > 0 && F.rows() > 0, "edit: the mesh is empty");
  DRAGD3D_CHECK(!s.handles.empty(), "handles: at least one handle is needed");
  DRAGD3D_CHECK(s.normalisation.scale > 0 && std::isfinite(s.normalisation.scale),
                "normalisation.scale = {} must be positive and finite", s.normalisation.scale);
  if (s.device != "cpu") {
    DRAGD3D_CHECK(s.device.rfind("cuda", 0) == 0, "device = \"{}\": expected \"cpu\" or \"cuda\"", s.device);
    DRAGD3D_CHECK(torch::cuda::is_available(),
                  "device = \"{}\": this LibTorch build has no CUDA or no GPU is visible; use \"cpu\"", s.device);
  }
  diagonal_ = bounding_box_diagonal(V);

  std::vector<int> region = s.region_faces;
  if (region.empty()) {
    region.resize(F.rows());
    std::iota(region.begin(), region.end(), 0);
  }
  std::vector<char> in_region(F.rows(), 0);
  for (int f : region) {
    DRAGD3D_CHECK(f >= 0 && f < F.rows(), "region: face {} is out of range (mesh has {} faces)", f, F.rows());
    in_region[f] = 1;
  }
  std::vector<int> handle_faces;
  for (size_t h = 0; h < s.handles.size(); ++h) {
    const int f = s.handles[h].face;
    DRAGD3D_CHECK(f >= 0 && f < F.rows(), "handles[{}].face = {} is out of range (mesh has {} faces)", h, f,
                  F.rows());
    DRAGD3D_CHECK(in_region[f], "handles[{}]: face {} is not in the region of influence", h, f);
    handle_faces.push_back(f);
  }

  const Eigen::MatrixXd Vn = apply_normalisation(V, s.normalisation);
  full_rest_n_ = to_tensor(Vn);
  roi_ = extract_submesh(Vn, F, region, handle_faces);
  if (roi_.dropped_components > 0)
    log::warn("region: {} connected component(s) without a handle are left unchanged", roi_.dropped_components);
  const int64_t m = roi_.F.rows(), n = roi_.V.rows();
  vertex_to_full_ = torch::empty({n}, kI64);
  for (int64_t i = 0; i < n; ++i) vertex_to_full_.data_ptr<int64_t>()[i] = roi_.vertex_to_full[i];

  // Pins: handles whose target is their own rest point. Their corners are held exactly by the
  // solve (Dirichlet), so a pin neither moves nor adds a loss; they fix their component's
  // translation instead of the re-centring.
  pinned_.assign(s.handles.size(), 0);
  for (size_t h = 0; h < s.handles.size(); ++h) pinned_[h] = is_pin(V, F, s.handles[h], diagonal_);
  const bool pins = std::find(pinned_.begin(), pinned_.end(), 1) != pinned_.end();
  const bool whole = roi_.boundary_vertices.empty() && !pins;
  DRAGD3D_CHECK(!(roi_.boundary_vertices.empty() && !pins && s.boundary == BoundaryMode::Hard),
                "boundary = \"hard\": the region has no boundary (it covers whole components); use \"soft\"");
  setup_times_.submesh = ms_since(t_stage);
  t_stage = std::chrono::steady_clock::now();
  solver_ = make_solver();
  {
    const JacobianStack& J = solver_->rest_jacobians();
    J_ = torch::empty({m, 3, 3}, kF64);
    std::copy(J.data(), J.data() + 9 * m, J_.data_ptr<double>());
  }
  setup_times_.factorisation = ms_since(t_stage);
  t_stage = std::chrono::steady_clock::now();

  // Regulariser coefficients: DESIGN §1.3, the released code's area weighting.
  graph_ = face_graph(roi_.F);
  std::vector<int> roi_full(m);
  for (int64_t i = 0; i < m; ++i) roi_full[i] = roi_.face_to_full[i];
  weights_ = face_weights(s.weights, roi_full, s.rigid_faces);
  const Eigen::VectorXd area = face_areas(roi_.V, roi_.F);
  const double total_area = area.sum();
  const double mean_area = total_area / static_cast<double>(m);
  const int num_rigid = weights_.num_rigid();
  const bool free = s.parameterisation == Parameterisation::Free;
  const bool vertex = s.parameterisation == Parameterisation::Vertex;
  regulariser_ = s.regulariser && !vertex;
  const int64_t E = graph_.num_pairs();
  std::vector<double> rp(E), sp(E), rf(m), sf(m);
  const int64_t* pp = graph_.pairs.data_ptr<int64_t>();
  for (int64_t e = 0; e < E; ++e) {
    const int64_t i = pp[2 * e], j = pp[2 * e + 1];
    const double w = 0.5 * (area[i] + area[j]) / total_area;
    rp[e] = (weights_.a[i] + weights_.a[j]) * w;
    sp[e] = (weights_.b[i] + weights_.b[j]) * w;
  }
  for (int64_t i = 0; i < m; ++i) {
    rf[i] = weights_.d[i] * area[i] / total_area;
    sf[i] = weights_.c[i] * area[i] / total_area;
    if (weights_.rigid[i]) sf[i] += weights_.rigid_c * area[i] / (num_rigid * mean_area);
  }
  if (free) {  // T plays both roles: neighbour a + b, identity c + d (+ mask)
    for (int64_t e = 0; e < E; ++e) rp[e] += sp[e];
    for (int64_t i = 0; i < m; ++i) rf[i] += sf[i];
  }
  if (!regulariser_) {  // the paper's Fig. ablation_reg (or no R, S to regularise)
    std::fill(rp.begin(), rp.end(), 0.0);
    std::fill(sp.begin(), sp.end(), 0.0);
    std::fill(rf.begin(), rf.end(), 0.0);
    std::fill(sf.begin(), sf.end(), 0.0);
  }
  // All-zero identity weights (the default mode's c = d = 0) skip their pass entirely.
  auto any = [](const std::vector<double>& v) { return std::any_of(v.begin(), v.end(), [](double x) { return x != 0; }); };
  rot_pair_w_ = vec_tensor(rp);
  rot_face_w_ = any(rf) ? vec_tensor(rf) : at::Tensor();
  str_pair_w_ = vec_tensor(sp);
  str_face_w_ = any(sf) ? vec_tensor(sf) : at::Tensor();

  // L_bd data.
  const int64_t nb = static_cast<int64_t>(roi_.boundary_vertices.size());
  bd_vertices_ = torch::empty({nb}, kI64);
  bd_rest_ = torch::empty({nb, 3}, kF64);
  for (int64_t i = 0; i < nb; ++i) {
    const int v = roi_.boundary_vertices[i];
    bd_vertices_.data_ptr<int64_t>()[i] = v;
    for (int k = 0; k < 3; ++k) bd_rest_.data_ptr<double>()[3 * i + k] = roi_.V(v, k);
  }
  std::vector<double> bf(m, 0.0);
  if (!vertex)  // the vertex parameterisation has no boundary-face parameters
    for (int f : roi_.boundary_faces) bf[f] = 1.0 / static_cast<double>(roi_.boundary_faces.size());
  bd_face_w_ = vec_tensor(bf);
  if (vertex) {
    rest_roi_ = to_tensor(roi_.V);
    if (s.boundary == BoundaryMode::Hard) {  // the boundary vertices are held: their displacement is masked out
      movable_ = torch::ones({n, 1}, kF64);
      for (int v : roi_.boundary_vertices) movable_[v][0] = 0.0;
    }
  }

  // No identity terms to step without R, S or T.
  proximal_ = s.optimiser == Optimiser::AdanProx && s.reg_norm == RegNorm::L2 && !vertex;
  if (proximal_) {
    const bool bd = nb > 0;
    // One pass per vector: scanning reg_w inside the loop made the constructor O(m²).
    auto identity_weights = [&](const std::vector<double>& reg_w) {
      std::vector<double> u(m, 0.0);
      if (any(reg_w)) u = reg_w;
      if (bd)
        for (int64_t i = 0; i < m; ++i) u[i] += s.lambda_boundary * bf[i];
      ProximalRows p;
      for (int64_t i = 0; i < m; ++i)
        if (u[i] > 0) {
          p.rows.push_back(i);
          p.u.push_back(u[i]);
        }
      return p;
    };
    if (free) {
      prox_free_ = identity_weights(rf);
    } else {
      prox_rot_ = identity_weights(rf);
      prox_str_ = identity_weights(sf);
    }
  }

  // L_user data.
  const int64_t h = static_cast<int64_t>(s.handles.size());
  handle_corners_ = torch::empty({h, 3}, kI64);
  handle_bary_ = torch::empty({h, 3}, kF64);
  handle_targets_ = torch::empty({h, 3}, kF64);
  for (int64_t k = 0; k < h; ++k) {
    const SurfaceHandle& hd = s.handles[k];
    const int local = roi_.face_from_full[hd.face];
    DRAGD3D_CHECK(local >= 0, "handles[{}]: face {} is not in the region of influence", k, hd.face);
    DRAGD3D_CHECK(hd.target.allFinite(), "handles[{}].target is not finite", k);
    const Eigen::Vector3d t = (hd.target - s.normalisation.center) * s.normalisation.scale;
    for (int c = 0; c < 3; ++c) {
      handle_corners_[k][c] = roi_.F(local, c);
      handle_bary_[k][c] = hd.barycentric[c];
      handle_targets_[k][c] = t[c];
    }
  }

  params_ = identity_parameters(vertex ? n : m, s.parameterisation, whole);
  guard_ = s.fold_guard && s.parameterisation == Parameterisation::RotationStretch;
  fold_ = fold_barrier(Vn, F);  // also what flipped_faces() counts, with the guard or without
  if (guard_) {
    DRAGD3D_CHECK(s.lambda_fold >= 0 && std::isfinite(s.lambda_fold), "weights.fold = {} must be >= 0 and finite",
                  s.lambda_fold);
    // L_bd's reference is the solved rest pose, which differs from the rest positions by the
    // solve's rounding: then every gradient is an exact 0 at rest, and a pin alone moves nothing
    // (Adan normalises a rounding-sized gradient into a full step, and L_reg's non-squared norms
    // then keep it going: the released code drifts so).
    if (bd_vertices_.numel() > 0) {
      torch::NoGradGuard no_grad;
      bd_rest_ = vertices_of(params_).index_select(0, bd_vertices_).contiguous();
    }
  }
  std::vector<torch::Tensor> list;
  if (vertex) {
    list.push_back(params_.displacement);
  } else if (free) {
    list.push_back(params_.free);
  } else {
    list.push_back(params_.rotation);
    list.push_back(params_.stretch);
  }
  if (whole) list.push_back(params_.translation);
  optimizer_ = std::make_unique<Adan>(list, AdanOptions(s.learning_rate));
  optimizer_->keep_previous(guard_);
  setup_times_.regulariser = ms_since(t_stage);
  setup_times_.total = ms_since(t_start);
}

Edit::LossTensors Edit::losses(const DeformParameters& p, bool with_prior, StageTimes* times) {
  return losses(p, with_prior, times, false, false);
}

Edit::LossTensors Edit::losses(const DeformParameters& p, bool with_prior, StageTimes* times, bool proximal,
                               bool accept) {
  const EditSettings& s = settings_;
  const auto t0 = std::chrono::steady_clock::now();
  LossTensors f;
  if (accept) {  // p is params_: the pending step is checked before anything else (the prior) runs
    f.V = accepted_vertices(f.fold, f.fold_stats);
  } else {
    f.V = vertices_of(p);
    f.fold = guard_ ? fold_.loss(f.V, &f.fold_stats) : torch::zeros({}, kF64);
  }
  f.points = handle_points(f.V, handle_corners_, handle_bary_);
  f.user = user_loss(f.points, handle_targets_);

  const bool free = p.kind == Parameterisation::Free;
  static const at::Tensor kRotI = torch::tensor(std::vector<double>(kIdentityRotation6d, kIdentityRotation6d + 6), kF64);
  static const at::Tensor kStrI = torch::tensor(std::vector<double>(kIdentityStretch6d, kIdentityStretch6d + 6), kF64);
  static const at::Tensor kFreeI = torch::eye(3, kF64).reshape({9});
  const bool has_boundary = bd_vertices_.numel() > 0;
  if (p.kind == Parameterisation::Vertex) {  // no R, S: L_reg is 0, L_bd its vertex term
    f.reg = torch::zeros({}, kF64);
    f.boundary = has_boundary ? (f.V.index_select(0, bd_vertices_) - bd_rest_).square().mean() : torch::zeros({}, kF64);
  } else if (!proximal) {  // the released code's loss, every term with its gradient
    if (!regulariser_) {
      f.reg = torch::zeros({}, kF64);
    } else if (free) {
      f.reg = difference_norm_loss(p.free, graph_, rot_pair_w_, kFreeI, rot_face_w_, s.reg_norm);
    } else {
      f.reg = difference_norm_loss(p.rotation, {rot_pair_w_, kRotI, rot_face_w_}, p.stretch,
                                   {str_pair_w_, kStrI, str_face_w_}, graph_, s.reg_norm);
    }
    if (has_boundary) {
      f.boundary = (f.V.index_select(0, bd_vertices_) - bd_rest_).square().mean();
      if (free) {
        f.boundary = f.boundary + difference_norm_loss(p.free, graph_, {}, kFreeI, bd_face_w_, s.reg_norm);
      } else {
        f.boundary = f.boundary +
                     difference_norm_loss(p.stretch, graph_, {}, kStrI, bd_face_w_, s.reg_norm) +
                     difference_norm_loss(p.rotation, graph_, {}, kRotI, bd_face_w_, s.reg_norm);
      }
    } else {
      f.boundary = torch::zeros({}, kF64);
    }
  } else {  // the same values; the identity terms without a gradient (proximal_step() steps them)
    if (!regulariser_) {
      f.reg = torch::zeros({}, kF64);
    } else if (free) {
      f.reg = difference_norm_loss(p.free, graph_, rot_pair_w_, kFreeI, at::Tensor(), s.reg_norm);
    } else {
      f.reg = difference_norm_loss(p.rotation, {rot_pair_w_, kRotI, at::Tensor()}, p.stretch,
                                   {str_pair_w_, kStrI, at::Tensor()}, graph_, s.reg_norm);
    }
    f.boundary = has_boundary ? (f.V.index_select(0, bd_vertices_) - bd_rest_).square().mean() : torch::zeros({}, kF64);
    // Constants here (no graph); added with grad mode on so the neighbour terms keep theirs.
    auto identity = [&](const at::Tensor& P, const at::Tensor& ref, const at::Tensor& w) {
      torch::NoGradGuard no_grad;
      return w.defined() ? difference_norm_loss(P.detach(), graph_, {}, ref, w, s.reg_norm) : torch::zeros({}, kF64);
    };
    if (free) {
      f.reg = f.reg + identity(p.free, kFreeI, rot_face_w_);
      if (has_boundary) f.boundary = f.boundary + identity(p.free, kFreeI, bd_face_w_);
    } else {
      f.reg = f.reg + (identity(p.rotation, kRotI, rot_face_w_) + identity(p.stretch, kStrI, str_face_w_));
      if (has_boundary)
        f.boundary = f.boundary + (identity(p.stretch, kStrI, bd_face_w_) + identity(p.rotation, kRotI, bd_face_w_));
    }
  }
  f.total = s.lambda_user * f.user + f.reg + s.lambda_boundary * f.boundary;
  // Only where a face is inside the barrier, so an edit that never nears a fold keeps its bits.
  if (f.fold_stats.active_faces > 0 || f.fold_stats.active_creases > 0) f.total = f.total + s.lambda_fold * f.fold;
  if (times) times->poisson = ms_since(t0);
  if (with_prior && s.prior) {
    PriorInput in;
    in.iteration = iteration_;
    in.roi_vertices = s.device == "cpu" ? f.V : f.V.to(torch::Device(s.device));
    // The full mesh is copied to the device only by a prior that asks for it.
    in.full_vertices = [base = full_rest_n_, index = vertex_to_full_](const at::Tensor& roi) {
      return base.to(roi.device()).index_copy(0, index.to(roi.device()), roi);
    };
    in.roi_to_full = vertex_to_full_;
    in.times = times;
    f.prior = s.prior(in);
    if (f.prior.defined()) f.total = f.total + f.prior.to(torch::kCPU, torch::kFloat64);
  }
  return f;
}

LossTerms Edit::terms_of(const LossTensors& f) const {
  LossTerms t;
  t.iteration = iteration_;
  t.total = f.total.item<double>();
  t.user = f.user.item<double>();
  t.reg = f.reg.item<double>();
  t.boundary = f.boundary.item<double>();
  t.prior = f.prior.defined() ? f.prior.item<double>() : 0.0;
  t.fold = f.fold.item<double>();
  t.fold_active_faces = f.fold_stats.active_faces;
  t.fold_active_creases = f.fold_stats.active_creases;
  const at::Tensor d = (f.points.detach() - handle_targets_).square().sum(1).sqrt();
  t.max_handle_error = d.max().item<double>() / settings_.normalisation.scale;
  t.max_handle_error_pct = 100.0 * t.max_handle_error / diagonal_;
  t.learning_rate = adan_learning_rate(settings_.learning_rate, iteration_, settings_.lr_decay);
  return t;
}

bool Edit::is_pin(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F, const SurfaceHandle& h, double diagonal) {
  Eigen::Vector3d rest = Eigen::Vector3d::Zero();
  for (int c = 0; c < 3; ++c) rest += h.barycentric[c] * V.row(F(h.face, c)).transpose();
  return (h.target - rest).norm() <= kPinTolerance * diagonal;
}

std::shared_ptr<const PoissonSolver> Edit::make_solver() const {
  PoissonOptions po;
  po.boundary = settings_.boundary;
  po.anchor_vertices = roi_.boundary_vertices;
  for (size_t h = 0; h < pinned_.size(); ++h) {
    if (!pinned_[h]) continue;
    const SurfaceHandle& hd = settings_.handles[h];
    const int local = roi_.face_from_full[hd.face];
    for (int c = 0; c < 3; ++c)
      if (hd.barycentric[c] != 0) po.pinned_vertices.push_back(roi_.F(local, c));
  }
  return std::make_shared<const PoissonSolver>(roi_.V, roi_.F, po);
}

void Edit::set_targets(const std::vector<Eigen::Vector3d>& targets) {
  const int64_t h = handle_targets_.size(0);
  DRAGD3D_CHECK(static_cast<int64_t>(targets.size()) == h, "set_targets: {} target(s) for {} handle(s)",
                targets.size(), h);
  for (int64_t k = 0; k < h; ++k)
    DRAGD3D_CHECK(targets[k].allFinite(), "handles[{}].target is not finite", k);
  const Normalisation& n = settings_.normalisation;
  double* t = handle_targets_.data_ptr<double>();
  bool released = false;
  for (int64_t k = 0; k < h; ++k) {
    settings_.handles[k].target = targets[k];
    const Eigen::Vector3d tn = (targets[k] - n.center) * n.scale;
    for (int c = 0; c < 3; ++c) t[3 * k + c] = tn[c];
    if (pinned_[k] && !is_pin(V_input_, F_input_, settings_.handles[k], diagonal_)) {
      pinned_[k] = 0;  // a pin that was given a target is a handle from now on
      released = true;
    }
  }
  if (released) solver_ = make_solver();  // the same pose; the freed corners follow L_user now
}

void Edit::restore_parameters(const DeformParameters& from) {
  DRAGD3D_CHECK(from.kind == params_.kind, "restore_parameters: another parameterisation");
  torch::NoGradGuard no_grad;
  auto copy = [](at::Tensor& to, const at::Tensor& src, const char* name) {
    DRAGD3D_CHECK(to.defined() == src.defined() && (!to.defined() || to.sizes() == src.sizes()),
                  "restore_parameters: {} has another shape (a different region?)", name);
    if (to.defined()) to.copy_(src);
  };
  copy(params_.rotation, from.rotation, "rotation");
  copy(params_.stretch, from.stretch, "stretch");
  copy(params_.free, from.free, "free");
  copy(params_.displacement, from.displacement, "displacement");
  copy(params_.translation, from.translation, "translation");
  step_pending_ = false;  // the restored pose is the new starting point
}

at::Tensor Edit::accepted_vertices(at::Tensor& fold, FoldStats& stats) {
  at::Tensor V = vertices_of(params_);
  if (!guard_) {
    fold = torch::zeros({}, kF64);
    stats = FoldStats{};
    return V;
  }
  fold = fold_.loss(V, &stats);
  if (!step_pending_) return V;
  step_pending_ = false;
  // Halve the step (θ ← θ_accepted + ½(θ − θ_accepted)) while it folds a face; after
  // kMaxHalvings the step is dropped: the accepted iterate had no fold.
  constexpr int kMaxHalvings = 12;
  for (int k = 1; stats.folded_faces > 0 && k <= kMaxHalvings + 1; ++k) {
    {
      torch::NoGradGuard no_grad;
      auto back = [&](at::Tensor& x) {
        if (!x.defined()) return;
        const at::Tensor a = optimizer_->previous(x);
        if (!a.defined()) return;  // the step did not change it
        if (k > kMaxHalvings)
          x.copy_(a);
        else
          x.sub_(a).mul_(0.5).add_(a);
      };
      back(params_.rotation);
      back(params_.stretch);
      back(params_.translation);
    }
    ++halvings_;
    V = vertices_of(params_);
    fold = fold_.loss(V, &stats);
  }
  return V;
}

void Edit::settle() {
  if (!step_pending_) return;
  torch::NoGradGuard no_grad;
  at::Tensor fold;
  FoldStats stats;
  accepted_vertices(fold, stats);
}

LossTerms Edit::step() {
  adapt_threads();  // fewer threads while other processes keep cores busy (core/threads.h)
  const auto t0 = std::chrono::steady_clock::now();
  optimizer_->set_learning_rate(adan_learning_rate(settings_.learning_rate, iteration_, settings_.lr_decay));
  optimizer_->zero_grad();
  StageTimes stages;
  LossTensors f = losses(params_, true, &stages, proximal_, true);
  auto t1 = std::chrono::steady_clock::now();
  f.total.backward();
  stages.backward = ms_since(t1);
  LossTerms t = terms_of(f);
  t.refused_halvings = std::exchange(halvings_, 0);
  t1 = std::chrono::steady_clock::now();
  step_pending_ = guard_;  // Adan keeps the parameters from before the step (keep_previous)
  optimizer_->step();
  if (proximal_) proximal_step(t.learning_rate);
  stages.optimiser = ms_since(t1);
  ++iteration_;
  t.stages = stages;
  t.threads = at::get_num_threads();
  t.milliseconds = ms_since(t0);
  return t;
}

void Edit::proximal_step(double lr) {
  torch::NoGradGuard no_grad;
  // Only the faces with an identity term: the denominator of those rows, not of the whole
  // parameter (three passes over 12 numbers per face were most of the step at 277k faces).
  auto block = [&](at::Tensor& P, const double* ref, const ProximalRows& p) {
    if (!P.grad().defined() || p.rows.empty()) return;  // not stepped (no gradient reached it)
    const int k = static_cast<int>(P.size(1));
    std::vector<double> d(p.rows.size() * static_cast<size_t>(k));
    optimizer_->denominator_rows(P, p.rows, d.data());
    double* x = P.data_ptr<double>();
    at::parallel_for(0, static_cast<int64_t>(p.rows.size()), 512, [&](int64_t begin, int64_t end) {
      double a[9];
      for (int64_t r = begin; r < end; ++r) {
        for (int j = 0; j < k; ++j) a[j] = d[k * r + j] / lr;
        proximal_group(x + k * p.rows[r], ref, a, p.u[r], k);
      }
    });
  };
  static const double kFreeIdentity[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
  if (params_.free.defined()) {
    block(params_.free, kFreeIdentity, prox_free_);
  } else {
    block(params_.rotation, kIdentityRotation6d, prox_rot_);
    block(params_.stretch, kIdentityStretch6d, prox_str_);
  }
}

LossTerms Edit::evaluate() {
  torch::NoGradGuard no_grad;
  const LossTensors f = losses(params_, true, nullptr, false, true);
  LossTerms t = terms_of(f);
  t.refused_halvings = std::exchange(halvings_, 0);
  return t;
}

at::Tensor Edit::vertices_of(const DeformParameters& p) {
  if (p.kind == Parameterisation::Vertex)
    return movable_.defined() ? rest_roi_ + p.displacement * movable_ : rest_roi_ + p.displacement;
  at::Tensor V = poisson_solve(solver_, deformed_jacobians(p, J_));
  if (p.translation.defined()) V = V + p.translation;
  return V;
}

at::Tensor Edit::roi_vertices_normalised() {
  settle();
  torch::NoGradGuard no_grad;
  return vertices_of(params_);
}

Eigen::MatrixXd Edit::vertices() {
  const Eigen::MatrixXd Vs = to_matrix(roi_vertices_normalised());
  Eigen::MatrixXd out = V_input_;
  const Normalisation& nz = settings_.normalisation;
  for (Eigen::Index i = 0; i < Vs.rows(); ++i)
    out.row(roi_.vertex_to_full[i]) = Vs.row(i) / nz.scale + nz.center.transpose();
  return out;
}

Eigen::MatrixXd Edit::handle_positions() {
  torch::NoGradGuard no_grad;
  const at::Tensor p = handle_points(roi_vertices_normalised(), handle_corners_, handle_bary_);
  Eigen::MatrixXd out = to_matrix(p);
  const Normalisation& nz = settings_.normalisation;
  for (Eigen::Index i = 0; i < out.rows(); ++i) out.row(i) = out.row(i) / nz.scale + nz.center.transpose();
  return out;
}

int Edit::flipped_faces() {
  torch::NoGradGuard no_grad;
  FoldStats stats;
  fold_.loss(roi_vertices_normalised(), &stats);
  return stats.flipped_faces;
}

FoldBarrier Edit::fold_barrier(const Eigen::MatrixXd& Vn, const Eigen::MatrixXi& F) const {
  // The collar: faces outside the region with a corner on it (the soft boundary moves them).
  // Their outside corners are fixed points, numbered after the ROI's vertices.
  std::vector<Eigen::RowVector3i> collar;
  std::vector<Eigen::RowVector3d> fixed;
  std::vector<int> fixed_index(Vn.rows(), -1);
  const int n = static_cast<int>(roi_.V.rows());
  for (Eigen::Index f = 0; f < F.rows(); ++f) {
    if (roi_.face_from_full[f] >= 0) continue;
    bool touches = false;
    for (int c = 0; c < 3; ++c) touches = touches || roi_.vertex_from_full[F(f, c)] >= 0;
    if (!touches) continue;
    const Eigen::Vector3d p0 = Vn.row(F(f, 0)), p1 = Vn.row(F(f, 1)), p2 = Vn.row(F(f, 2));
    if (!((p1 - p0).cross(p2 - p0).norm() > 0)) continue;  // no orientation to keep
    Eigen::RowVector3i face;
    for (int c = 0; c < 3; ++c) {
      const int v = F(f, c), local = roi_.vertex_from_full[v];
      if (local >= 0) {
        face[c] = local;
        continue;
      }
      if (fixed_index[v] < 0) {
        fixed_index[v] = n + static_cast<int>(fixed.size());
        fixed.push_back(Vn.row(v));
      }
      face[c] = fixed_index[v];
    }
    collar.push_back(face);
  }
  Eigen::MatrixXi C(static_cast<Eigen::Index>(collar.size()), 3);
  for (size_t i = 0; i < collar.size(); ++i) C.row(static_cast<Eigen::Index>(i)) = collar[i];
  Eigen::MatrixXd P(static_cast<Eigen::Index>(fixed.size()), 3);
  for (size_t i = 0; i < fixed.size(); ++i) P.row(static_cast<Eigen::Index>(i)) = fixed[i];
  return FoldBarrier(roi_.V, roi_.F, C, P, settings_.fold_epsilon,
                     settings_.fold_crease_epsilon);
}

at::Tensor Edit::face_rotations() {
  settle();
  DRAGD3D_CHECK(params_.rotation.defined(), "face_rotations: the {} parameterisation has no rotations",
                to_string(params_.kind));
  return rotation_matrices(params_.rotation);
}

at::Tensor Edit::face_stretches() {
  settle();
  DRAGD3D_CHECK(params_.stretch.defined(), "face_stretches: the {} parameterisation has no stretches",
                to_string(params_.kind));
  return stretch_matrices(params_.stretch);
}

}  // namespace dragd3d
