#include "dragd3d/geometry/poisson.h"

#include <cholmod.h>

#include <algorithm>
#include <mutex>
#include <numeric>

#include "dragd3d/core/check.h"

namespace dragd3d {

namespace {

// Component id (0, 1, ...) of each vertex, over shared faces; unreferenced vertices get their own.
std::vector<int> vertex_components(const Eigen::MatrixXi& F, int n) {
  std::vector<int> parent(n);
  std::iota(parent.begin(), parent.end(), 0);
  auto find = [&](int x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  };
  for (Eigen::Index f = 0; f < F.rows(); ++f)
    for (int c = 0; c < 3; ++c) parent[find(F(f, c))] = find(F(f, (c + 1) % 3));
  std::vector<int> id(n, -1), out(n);
  int next = 0;
  for (int v = 0; v < n; ++v) {
    const int r = find(v);
    if (id[r] < 0) id[r] = next++;
    out[v] = id[r];
  }
  return out;
}

}  // namespace

struct PoissonSolver::Impl {
  PoissonOptions options;
  Eigen::MatrixXd V0;
  Eigen::MatrixXi F;
  SparseMatrixd G;           // ∇, 3m×n
  SparseMatrixd GtA;         // ∇ᵀA, n×3m (the right-hand-side operator)
  Eigen::VectorXd mass;      // diag(A), 3m
  SparseMatrixd L;           // ∇ᵀA∇, n×n
  JacobianStack J0;
  std::vector<int> free_to_full;   // reduced index → vertex
  std::vector<int> full_to_free;   // vertex → reduced index, -1 when pinned / Dirichlet
  SparseMatrixd L_fb;              // L restricted to free rows × fixed columns (Hard)
  Eigen::MatrixXd X_fixed;         // positions of the fixed vertices (Hard)
  std::vector<int> anchors;        // vertices whose bounding box centre is kept (Soft)
  Eigen::RowVector3d anchor_centre;

  cholmod_common common{};
  cholmod_factor* factor = nullptr;
  std::mutex mutex;  // CHOLMOD's solve workspace is shared
  cholmod_dense* X = nullptr;
  cholmod_dense* Y = nullptr;
  cholmod_dense* E = nullptr;
  cholmod_dense* B = nullptr;

  ~Impl() {
    if (factor) cholmod_free_factor(&factor, &common);
    for (cholmod_dense** d : {&X, &Y, &E, &B})
      if (*d) cholmod_free_dense(d, &common);
    cholmod_finish(&common);
  }

  int n() const { return static_cast<int>(V0.rows()); }
  int n_free() const { return static_cast<int>(free_to_full.size()); }

  // x = L_r⁻¹ b for the reduced system; b and x are n_free×3.
  Eigen::MatrixXd reduced_solve(const Eigen::MatrixXd& b) {
    std::lock_guard<std::mutex> lock(mutex);
    if (!B) B = cholmod_allocate_dense(n_free(), 3, n_free(), CHOLMOD_REAL, &common);
    std::copy(b.data(), b.data() + b.size(), static_cast<double*>(B->x));
    const int ok = cholmod_solve2(CHOLMOD_A, factor, B, nullptr, &X, nullptr, &Y, &E, &common);
    DRAGD3D_CHECK_AS(SolverError, ok && common.status == CHOLMOD_OK,
                     "Poisson solve: CHOLMOD solve failed (status {})", common.status);
    Eigen::MatrixXd x(n_free(), 3);
    const double* xs = static_cast<const double*>(X->x);
    std::copy(xs, xs + x.size(), x.data());
    return x;
  }
};

PoissonSolver::PoissonSolver(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F, PoissonOptions options)
    : impl_(std::make_unique<Impl>()) {
  Impl& s = *impl_;
  s.options = std::move(options);
  s.V0 = V;
  s.F = F;
  s.G = gradient_operator(V, F);
  s.mass = mass_matrix_diagonal(V, F);
  s.GtA = SparseMatrixd(s.G.transpose()) * s.mass.asDiagonal();
  s.L = cotangent_laplacian(V, F);
  s.J0 = face_jacobians(s.G, V);
  const int n = s.n();
  for (int a : s.options.anchor_vertices)
    DRAGD3D_CHECK(a >= 0 && a < n, "PoissonSolver: anchor vertex {} is out of range (mesh has {} vertices)", a, n);

  if (s.options.boundary == BoundaryMode::Hard)
    DRAGD3D_CHECK(!s.options.anchor_vertices.empty(),
                  "PoissonSolver: boundary \"hard\" needs ROI boundary vertices, and this region has "
                  "none (it is a whole component); use boundary \"soft\"");
  // A singular system would still factor (with a tiny pivot) and give garbage: check first.
  const std::vector<int> component = vertex_components(F, n);
  const int components = *std::max_element(component.begin(), component.end()) + 1;
  if (s.options.boundary == BoundaryMode::Soft) {
    DRAGD3D_CHECK_AS(SolverError, components == 1,
                     "Laplacian not positive definite: the region has {} connected components; "
                     "dragd3d keeps the one with the handles — pass --keep-components to override",
                     components);
  } else {
    std::vector<char> anchored(components, 0);
    for (int a : s.options.anchor_vertices) anchored[component[a]] = 1;
    for (int c = 0; c < components; ++c)
      DRAGD3D_CHECK_AS(SolverError, anchored[c],
                       "Laplacian not positive definite: {} of the region's {} connected components "
                       "touch no boundary vertex, so boundary \"hard\" cannot fix them; use "
                       "boundary \"soft\" or a region that is one component",
                       std::count(anchored.begin(), anchored.end(), 0), components);
  }

  std::vector<char> fixed(n, 0);
  if (s.options.boundary == BoundaryMode::Hard) {
    for (int a : s.options.anchor_vertices) fixed[a] = 1;
  } else {
    fixed[0] = 1;  // Pin one vertex; the re-centring below removes its arbitrariness.
    s.anchors = s.options.anchor_vertices;
    if (s.anchors.empty()) {
      s.anchors.resize(n);
      std::iota(s.anchors.begin(), s.anchors.end(), 0);
    }
    std::sort(s.anchors.begin(), s.anchors.end());
    s.anchors.erase(std::unique(s.anchors.begin(), s.anchors.end()), s.anchors.end());
    Eigen::RowVector3d lo = V.row(s.anchors[0]), hi = lo;
    for (int a : s.anchors) {
      lo = lo.cwiseMin(V.row(a));
      hi = hi.cwiseMax(V.row(a));
    }
    s.anchor_centre = 0.5 * (lo + hi);
  }
  s.full_to_free.assign(n, -1);
  std::vector<int> fixed_list;
  for (int v = 0; v < n; ++v) {
    if (fixed[v]) {
      fixed_list.push_back(v);
    } else {
      s.full_to_free[v] = static_cast<int>(s.free_to_full.size());
      s.free_to_full.push_back(v);
    }
  }
  DRAGD3D_CHECK(s.n_free() > 0, "PoissonSolver: every vertex is fixed; nothing to solve");
  std::vector<int> fixed_index(n, -1);
  for (size_t i = 0; i < fixed_list.size(); ++i) fixed_index[fixed_list[i]] = static_cast<int>(i);

  // Reduced L (free × free, lower triangle for CHOLMOD) and the free × fixed block.
  std::vector<Eigen::Triplet<double>> ff, fb;
  for (int col = 0; col < s.L.outerSize(); ++col)
    for (SparseMatrixd::InnerIterator it(s.L, col); it; ++it) {
      const int r = s.full_to_free[it.row()], c = s.full_to_free[it.col()];
      if (r >= 0 && c >= 0 && r >= c) ff.emplace_back(r, c, it.value());
      if (r >= 0 && c < 0) fb.emplace_back(r, fixed_index[it.col()], it.value());
    }
  SparseMatrixd Lr(s.n_free(), s.n_free());
  Lr.setFromTriplets(ff.begin(), ff.end());
  Lr.makeCompressed();
  s.L_fb = SparseMatrixd(s.n_free(), static_cast<Eigen::Index>(fixed_list.size()));
  s.L_fb.setFromTriplets(fb.begin(), fb.end());
  s.X_fixed.resize(static_cast<Eigen::Index>(fixed_list.size()), 3);
  for (size_t i = 0; i < fixed_list.size(); ++i) s.X_fixed.row(static_cast<Eigen::Index>(i)) = V.row(fixed_list[i]);

  cholmod_start(&s.common);
  s.common.supernodal = CHOLMOD_SIMPLICIAL;  // measured faster than supernodal for 3 RHS here
  s.common.final_ll = false;                 // LDLᵀ
  s.common.print = 0;
  s.common.error_handler = nullptr;
  cholmod_sparse A{};
  A.nrow = A.ncol = static_cast<size_t>(s.n_free());
  A.nzmax = static_cast<size_t>(Lr.nonZeros());
  A.p = Lr.outerIndexPtr();
  A.i = Lr.innerIndexPtr();
  A.x = Lr.valuePtr();
  A.stype = -1;  // symmetric, lower triangle stored
  A.itype = CHOLMOD_INT;
  A.xtype = CHOLMOD_REAL;
  A.dtype = CHOLMOD_DOUBLE;
  A.sorted = 1;
  A.packed = 1;
  s.factor = cholmod_analyze(&A, &s.common);
  DRAGD3D_CHECK_AS(SolverError, s.factor, "Poisson solver: CHOLMOD analysis failed (status {})", s.common.status);
  const int ok = cholmod_factorize(&A, s.factor, &s.common);
  DRAGD3D_CHECK_AS(SolverError, ok && s.common.status == CHOLMOD_OK,
                   "Laplacian not positive definite (CHOLMOD status {}): the region has degenerate "
                   "faces or unreferenced vertices; run `dragd3d info` on the mesh",
                   s.common.status);
}

PoissonSolver::~PoissonSolver() = default;
PoissonSolver::PoissonSolver(PoissonSolver&&) noexcept = default;
PoissonSolver& PoissonSolver::operator=(PoissonSolver&&) noexcept = default;

int PoissonSolver::num_vertices() const { return impl_->n(); }
int PoissonSolver::num_faces() const { return static_cast<int>(impl_->F.rows()); }
const PoissonOptions& PoissonSolver::options() const { return impl_->options; }
const SparseMatrixd& PoissonSolver::gradient() const { return impl_->G; }
const Eigen::VectorXd& PoissonSolver::mass() const { return impl_->mass; }
const SparseMatrixd& PoissonSolver::laplacian() const { return impl_->L; }
const Eigen::MatrixXd& PoissonSolver::rest_positions() const { return impl_->V0; }
const JacobianStack& PoissonSolver::rest_jacobians() const { return impl_->J0; }

Eigen::MatrixXd PoissonSolver::solve(const JacobianStack& M) const {
  Impl& s = *impl_;
  const Eigen::Index m = s.F.rows();
  DRAGD3D_CHECK(M.rows() == 3 * m, "PoissonSolver::solve: M has {} rows, expected 3·#F = {}", M.rows(), 3 * m);
  // Right-hand side ∇ᵀA·W with W's face block = M_fᵀ (W(3f+k, r) = M_f(r, k)).
  JacobianStack W(3 * m, 3);
  for (Eigen::Index f = 0; f < m; ++f) W.block<3, 3>(3 * f, 0) = M.block<3, 3>(3 * f, 0).transpose();
  const Eigen::MatrixXd rhs = s.GtA * W;
  Eigen::MatrixXd b(s.n_free(), 3);
  for (int i = 0; i < s.n_free(); ++i) b.row(i) = rhs.row(s.free_to_full[i]);
  if (s.options.boundary == BoundaryMode::Hard) b -= s.L_fb * s.X_fixed;
  const Eigen::MatrixXd x = s.reduced_solve(b);

  Eigen::MatrixXd out(s.n(), 3);
  if (s.options.boundary == BoundaryMode::Hard) {
    int j = 0;
    for (int v = 0; v < s.n(); ++v)
      out.row(v) = s.full_to_free[v] >= 0 ? Eigen::RowVector3d(x.row(s.full_to_free[v])) : Eigen::RowVector3d(s.X_fixed.row(j++));
    return out;
  }
  for (int v = 0; v < s.n(); ++v)
    out.row(v) = s.full_to_free[v] >= 0 ? Eigen::RowVector3d(x.row(s.full_to_free[v])) : Eigen::RowVector3d::Zero();
  Eigen::RowVector3d lo = out.row(s.anchors[0]), hi = lo;
  for (int a : s.anchors) {
    lo = lo.cwiseMin(out.row(a));
    hi = hi.cwiseMax(out.row(a));
  }
  out.rowwise() += s.anchor_centre - 0.5 * (lo + hi);
  return out;
}

JacobianStack PoissonSolver::solve_adjoint(const Eigen::MatrixXd& dV, const Eigen::MatrixXd& V_solved) const {
  Impl& s = *impl_;
  DRAGD3D_CHECK(dV.rows() == s.n() && dV.cols() == 3, "PoissonSolver::solve_adjoint: dV is {}×{}, expected {}×3",
                dV.rows(), dV.cols(), s.n());
  Eigen::MatrixXd g = dV;
  if (s.options.boundary == BoundaryMode::Soft) {
    // Re-centring V = x − (max_a x + min_a x)/2 + c₀: the first arg-max / arg-min anchor of each
    // coordinate carries −½ of the total gradient (a subgradient at ties).
    DRAGD3D_CHECK(V_solved.rows() == s.n() && V_solved.cols() == 3,
                  "PoissonSolver::solve_adjoint: V_solved is {}×{}, expected {}×3", V_solved.rows(),
                  V_solved.cols(), s.n());
    const Eigen::RowVector3d total = dV.colwise().sum();
    for (int r = 0; r < 3; ++r) {
      int amax = s.anchors[0], amin = s.anchors[0];
      for (int a : s.anchors) {
        if (V_solved(a, r) > V_solved(amax, r)) amax = a;
        if (V_solved(a, r) < V_solved(amin, r)) amin = a;
      }
      g(amax, r) -= 0.5 * total[r];
      g(amin, r) -= 0.5 * total[r];
    }
  }
  Eigen::MatrixXd gb(s.n_free(), 3);
  for (int i = 0; i < s.n_free(); ++i) gb.row(i) = g.row(s.free_to_full[i]);
  const Eigen::MatrixXd y = s.reduced_solve(gb);  // L symmetric: the adjoint is one more solve
  Eigen::MatrixXd grhs = Eigen::MatrixXd::Zero(s.n(), 3);
  for (int i = 0; i < s.n_free(); ++i) grhs.row(s.free_to_full[i]) = y.row(i);
  // rhs = ∇ᵀA·W  ⇒  dℓ/dW = A∇·(dℓ/drhs); face block of dℓ/dM is the transpose.
  const Eigen::MatrixXd gW = s.mass.asDiagonal() * (s.G * grhs);
  const Eigen::Index m = s.F.rows();
  JacobianStack gM(3 * m, 3);
  for (Eigen::Index f = 0; f < m; ++f) gM.block<3, 3>(3 * f, 0) = gW.block<3, 3>(3 * f, 0).transpose();
  return gM;
}

Eigen::MatrixXd PoissonSolver::solve_raw(const Eigen::MatrixXd& b) const {
  Impl& s = *impl_;
  DRAGD3D_CHECK(b.rows() == s.n() && b.cols() == 3, "PoissonSolver::solve_raw: b is {}×{}, expected {}×3",
                b.rows(), b.cols(), s.n());
  Eigen::MatrixXd br(s.n_free(), 3);
  for (int i = 0; i < s.n_free(); ++i) br.row(i) = b.row(s.free_to_full[i]);
  const Eigen::MatrixXd x = s.reduced_solve(br);
  Eigen::MatrixXd out = Eigen::MatrixXd::Zero(s.n(), 3);
  for (int i = 0; i < s.n_free(); ++i) out.row(s.free_to_full[i]) = x.row(i);
  return out;
}

}  // namespace dragd3d
