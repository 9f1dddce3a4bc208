// The Poisson solve of Neural Jacobian Fields (paper §3.1; DESIGN §1.1): the vertices whose
// Jacobians are least-squares closest to target matrices M solve L V = ∇ᵀA M. L is factored ONCE
// (CHOLMOD simplicial LDLᵀ) in the constructor; every solve is two triangular solves per
// coordinate. CHOLMOD stays behind a pimpl.
#pragma once

#include <Eigen/Core>
#include <memory>
#include <utility>
#include <vector>

#include "dragd3d/geometry/jacobians.h"

namespace dragd3d {

/// How the translation (L's null space, one per connected component) is fixed.
enum class BoundaryMode {
  /// The reference: pin one vertex, solve, then translate so that the centre of the bounding box
  /// of the anchor vertices (the ROI boundary; all vertices if it has none) matches the original.
  /// Per connected component: each component without a pinned vertex is pinned and re-centred on
  /// its own anchors (all its vertices when none of them is an anchor).
  Soft,
  /// The anchor (ROI boundary) vertices are Dirichlet constraints at their original positions.
  /// Every component needs an anchor or a pinned vertex.
  Hard,
};

struct PoissonOptions {
  PoissonOptions() = default;
  PoissonOptions(BoundaryMode mode, std::vector<int> anchors = {}, std::vector<int> pins = {})
      : boundary(mode), anchor_vertices(std::move(anchors)), pinned_vertices(std::move(pins)) {}

  BoundaryMode boundary = BoundaryMode::Soft;
  /// Vertex indices the translation is fixed by (see BoundaryMode). Empty with Soft: all
  /// vertices. Hard needs at least one.
  std::vector<int> anchor_vertices;
  /// Vertices held exactly at their rest positions in either mode (Dirichlet): the corners of
  /// zero-offset handles ("pins"). A component holding one is not re-centred.
  std::vector<int> pinned_vertices;
};

class PoissonSolver {
 public:
  /// Builds ∇, A, L of (V, F) and factors L (reduced by the pinned / Dirichlet vertices).
  /// `V` #V×3 rest positions (also the positions anchors and pins keep), `F` #F×3, one or more
  /// connected components (each has its translation fixed as BoundaryMode says).
  /// \throw InvalidInput on bad input; \throw SolverError when the factorisation fails, with
  /// what to do (a Hard component without an anchor, degenerate faces).
  PoissonSolver(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F, PoissonOptions options = {});
  ~PoissonSolver();
  PoissonSolver(PoissonSolver&&) noexcept;
  PoissonSolver& operator=(PoissonSolver&&) noexcept;

  int num_vertices() const;
  int num_faces() const;
  const PoissonOptions& options() const;
  const SparseMatrixd& gradient() const;      ///< ∇ (3m×n)
  const Eigen::VectorXd& mass() const;        ///< diag(A) (3m)
  const SparseMatrixd& laplacian() const;     ///< L = ∇ᵀA∇ (n×n)
  const Eigen::MatrixXd& rest_positions() const;
  const JacobianStack& rest_jacobians() const;  ///< J_f of the rest positions

  /// Vertices (#V×3) whose Jacobians best match `M` (3m×3 stack), translation fixed per options.
  Eigen::MatrixXd solve(const JacobianStack& M) const;

  /// Adjoint of solve: given dℓ/dV (#V×3), returns dℓ/dM (3m×3 stack). One more solve with
  /// the same factor. For Soft, `V_solved` (the output of the forward solve) decides which
  /// vertices span the anchors' bounding box (the re-centring is piecewise linear).
  JacobianStack solve_adjoint(const Eigen::MatrixXd& dV, const Eigen::MatrixXd& V_solved) const;

  /// The same two operations on raw row-major buffers, without allocating: `M` and `dM` are
  /// [m, 3, 3] (= a JacobianStack's memory), `V_out`, `dV` and `V_solved` are [n, 3].
  /// Shapes are not checked here: the Eigen overloads and poisson_op.h check them.
  void solve(const double* M, double* V_out) const;
  void solve_adjoint(const double* dV, const double* V_solved, double* dM) const;

  /// Raw solve L_r x = b with the reduced factor (#V×3 → #V×3, the pinned / Dirichlet rows
  /// zero). For benchmarks: the floor one iteration is compared against.
  Eigen::MatrixXd solve_raw(const Eigen::MatrixXd& b) const;

  /// Nonzeros of the reduced factor (what each triangular solve reads), and whether its fill-reducing
  /// ordering is METIS's nested dissection (large systems) rather than AMD.
  double factor_nonzeros() const;
  bool nested_dissection() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

namespace detail {

/// Whether solvers constructed from now on may use the AVX2 + FMA variants of the face loops
/// (when the CPU has them; default true). For tests of the portable loops on an AVX2 machine.
void set_poisson_avx2_allowed(bool allowed);

/// Solvers constructed from now on with at least this many free vertices solve columns 0–1 and
/// column 2 of each right-hand side at the same time when two threads or more are allowed (the
/// result is bit-equal to the three-column solve). For tests and benchmarks; the default is the
/// measured break-even (BENCHMARKS.md "Large meshes"). Returns the previous value.
int set_split_solve_min_vertices(int vertices);

/// Solvers constructed from now on with at least this many free vertices order the factor by
/// METIS's nested dissection instead of AMD (where CHOLMOD has METIS). For tests and benchmarks;
/// the default is measured (BENCHMARKS.md "Large meshes"). Returns the previous value.
int set_nested_dissection_min_vertices(int vertices);

}  // namespace detail

}  // namespace dragd3d
