// The fold guard of the default edit (DESIGN §1.2, docs/edit.md "Folds"): barriers on the
// orientation of each solved face and on the creases between neighbouring faces, and the
// feasibility test of the step that refuses a flip.
//
// The paper's model asks for Jacobians M_i = R_i S_i J_i and the Poisson solve returns the
// vertices whose Jacobians are least-squares closest to them; nothing in eq. (geo_reg) or L_user
// sees the orientation of the solved faces, and the symmetric stretch S_i may itself be a
// reflection, so a large drag is met by crumpling the surface next to the handle: faces flip, or
// neighbours fold onto each other and the surface passes through itself. For a face i with rest
// unit normal n_i, rest doubled area a_i and solved doubled-area normal N_i = (q1 − q0) × (q2 − q0),
// and for two faces i, j sharing an edge e:
//
//   c_i = N_i · n_i / a_i                       (1 at rest; ≤ 0: flipped, as `dragd3d metrics` counts it)
//   k_e = (1 + N_i·N_j / (|N_i| |N_j|)) / 2     (1 flat, 0: folded shut onto each other)
//   b(x; ε) = −((x − ε)/ε)² · ln(x/ε)  for 0 < x < ε,  0 for x ≥ ε          (eq. fold_barrier)
//   L_fold = Σ_i (A_i/A) · b(c_i; ε) + Σ_e ((A_i + A_j)/2A) · b(k_e; ε_e),  A = Σ_i A_i
//
// with ε_e = min(ε_crease, k_e^rest / 2), so a crease the input already has is not resisted.
// c_i is the area ratio times the cosine of the face's turn away from its rest normal; k_e falls
// to 0 as the dihedral angle closes. The faces are the ROI's and the collar's (faces outside the
// region with a corner on its boundary, which move with it in the soft mode). b is IPC's
// C²-at-ε log barrier (Li et al. 2020) scaled by 1/ε²; below x_lo = ε/1000 it continues as its
// second-order Taylor polynomial at x_lo, so a state past a fold still has a finite value and a
// gradient that points back. The step refusal (Edit::step) keeps every accepted iterate at
// c_i > 0 on every face. Inert where no face and no crease is inside its barrier: the value is an
// exact 0 with no autograd node and no step is refused.
#pragma once

#include <ATen/core/Tensor.h>

#include <Eigen/Core>
#include <vector>

namespace dragd3d {

/// What one evaluation of the barrier found.
struct FoldStats {
  double min_c = 1;        ///< the smallest c_i (≤ 0: some face is flipped)
  int active_faces = 0;    ///< faces with c_i < ε (inside the orientation barrier)
  int active_creases = 0;  ///< edges with k_e < ε_e (inside the crease barrier)
  int folded_faces = 0;    ///< faces with c_i ≤ 0
  int flipped_faces = 0;   ///< faces with c_i < 0 (the `dragd3d metrics` count)
};

/// The fixed data of the barrier for one ROI.
class FoldBarrier {
 public:
  FoldBarrier() = default;
  /// `V` #V×3 rest positions and `F` #F×3 faces of the ROI sub-mesh; `collar` #C×3 more faces
  /// whose corners are ROI vertices (< #V) or rows #V + k of `fixed` (#K×3, points that never
  /// move); `epsilon`, `crease_epsilon` in (0, 1).
  /// \throw InvalidInput on an epsilon outside (0, 1), an index out of range or a face of zero area.
  FoldBarrier(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F, const Eigen::MatrixXi& collar,
              const Eigen::MatrixXd& fixed, double epsilon, double crease_epsilon);

  /// L_fold (0-d, differentiable w.r.t. `V`) of the solved ROI vertices `V` [#V, 3] float64 CPU.
  /// Fills `stats` when non-null. \throw InvalidInput on shapes or dtypes.
  at::Tensor loss(const at::Tensor& V, FoldStats* stats = nullptr) const;

  /// The per-face c_i [#F + #C] of `V` (no gradient), ROI faces first, then the collar.
  at::Tensor orientation(const at::Tensor& V) const;

  double epsilon() const { return epsilon_; }
  int64_t num_faces() const { return static_cast<int64_t>(faces_.size() / 3); }

 private:
  // What the pass over the faces finds (FoldStats without the creases).
  struct FaceScan {
    double min_c = 1;
    int folded = 0, flipped = 0, active = 0;
    FaceScan operator+(const FaceScan& o) const {
      return {min_c < o.min_c ? min_c : o.min_c, folded + o.folded, flipped + o.flipped, active + o.active};
    }
  };
  // Of every face of the solved vertices `V`: the doubled-area normal N_i (normals_, #faces×3
  // row-major) and c_i (c_), in one pass that also counts what FaceScan holds.
  FaceScan solved_normals(const double* V) const;

  int64_t n_ = 0;                    // ROI vertices; corner indices ≥ n_ are rows of fixed_
  std::vector<int64_t> faces_;       // 3 per face: ROI faces, then the collar
  std::vector<double> fixed_;        // 3 per fixed point
  at::Tensor fixed_tensor_;          // the same, #K×3 (saved by the backward)
  std::vector<double> rest_normal_;  // 3 per face, unit
  std::vector<double> inv_area2_;    // per face: 1 / rest doubled area
  std::vector<double> weight_;       // per face: A_i / A
  std::vector<int64_t> pairs_;       // 2 per crease pair (faces sharing an edge)
  std::vector<double> pair_weight_;  // per pair: (A_i + A_j) / 2A
  std::vector<double> pair_eps_;     // per pair: ε_e
  double epsilon_ = 0.25;
  // Per-evaluation scratch, kept so an iteration allocates nothing of the mesh's size.
  mutable std::vector<double> normals_, c_, k_;
  mutable std::vector<int64_t> slot_;
};

/// b(x; ε) of eq. (fold_barrier) and its derivative, for tests. `epsilon` in (0, 1).
double fold_barrier_value(double x, double epsilon);
double fold_barrier_derivative(double x, double epsilon);

}  // namespace dragd3d
