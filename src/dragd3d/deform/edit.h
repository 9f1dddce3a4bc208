// One DragD3D edit's state (paper §3, DESIGN §1): the ROI sub-mesh, its prefactored Poisson
// solver, the per-face parameters, the losses' fixed data and the Adan optimiser. `step()`
// advances one iteration. Geometry-only (the paper's "without DDS" ablation) unless a prior term
// is plugged in through EditSettings::prior.
//
// Losses (DESIGN §1.3): L_total = λ_user·L_user + L_reg + λ_bd·L_bd (+ the prior term).
// L_reg's neighbour terms are weighted by (A_i + A_j)/2 and its identity terms by A_i, divided by
// the ROI's total area (= averaged over faces and divided by the mean face area); the mask's
// identity term is averaged over the masked faces. L_bd = MSE of the ROI boundary vertices +
// mean over boundary faces of n(s_f − s_I) + n(r_f − r_I), with the same norm n as L_reg
// (reg_norm). The free parameterisation regularises T with a + b (neighbours) and c + d (+ mask)
// (identity), and its L_bd term is mean n(T_f − I): the reference's ablation leaves this open.
//
// Frames: everything is optimised in the normalised frame of DESIGN §1.6 ((v − center)·scale),
// which is what the reference does and what the published weights were tuned in (the Jacobians
// and the Laplacian are scale-invariant, but L_user and the vertex part of L_bd are not: they
// scale with scale²). Results are mapped back to the input frame; vertices outside the ROI are
// copied bit-for-bit from the input, never round-tripped.
#pragma once

#include <ATen/core/Tensor.h>

#include <Eigen/Core>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "dragd3d/deform/fold_barrier.h"
#include "dragd3d/deform/losses.h"
#include "dragd3d/deform/parameters.h"
#include "dragd3d/deform/weights.h"
#include "dragd3d/geometry/poisson.h"
#include "dragd3d/geometry/submesh.h"
#include "dragd3d/render/camera.h"

namespace dragd3d {

class Adan;

/// A handle: a point on the surface (full-mesh face, barycentric weights in F's corner order)
/// and where it should go (input frame, mesh units).
struct SurfaceHandle {
  int face = -1;
  Eigen::Vector3d barycentric{1, 0, 0};
  Eigen::Vector3d target = Eigen::Vector3d::Zero();
};

/// Wall time of each stage of one iteration, in milliseconds (0: the stage did not run). The
/// prior fills render, vae_encode and unet; Edit::step the others. `backward` covers every
/// backward pass (VAE encoder, renderer, Poisson adjoint); `poisson` the forward geometry
/// (deformed Jacobians, Poisson solve, geometric losses).
struct StageTimes {
  double render = 0, vae_encode = 0, unet = 0, backward = 0, poisson = 0, optimiser = 0;
};

/// Wall times of the Edit's set-up (its constructor), in ms: what a large mesh waits for before
/// its first iteration (bench/edit_scaling_bench).
struct SetupTimes {
  double submesh = 0;        ///< normalisation, ROI extraction (components), index maps
  double factorisation = 0;  ///< operators (gradient, mass, Laplacian) and the CHOLMOD factorisation
  double regulariser = 0;    ///< face graph, per-face and per-pair weights, L_bd and L_user data
  double total = 0;
};

/// What a prior term receives each iteration (all in the normalised frame, differentiable).
struct PriorInput {
  int64_t iteration = 0;
  /// [n_roi, 3] deformed ROI vertices (sub-mesh order, see Edit::roi()) on the edit's device.
  at::Tensor roi_vertices;
  /// Maps ROI vertices to the full normalised mesh [n, 3] (outside-ROI rows constant).
  std::function<at::Tensor(const at::Tensor&)> full_vertices;
  /// [n_roi] int64 (CPU): the full mesh's row of each ROI vertex, the same tensor every iteration
  /// (a prior that keeps the rest of the mesh on its device scatters roi_vertices into it).
  at::Tensor roi_to_full;
  /// Where the prior writes its stage times (may be null).
  StageTimes* times = nullptr;
};

/// How an iteration steps the parameters. Under reg_norm l2 the identity terms — L_bd's
/// boundary-face terms mean‖s_f − s_I‖ + ‖r_f − r_I‖ and the mode's / mask's c, d terms — are
/// non-squared norms whose minimum is a kink at the identity; λ_bd = 100 makes the boundary faces'
/// kink the stiffest part of L_total. A gradient step cannot settle on a kink: with the released
/// code's Adan the boundary faces jump across it every iteration, L_bd alternates between two
/// values (a period-2 limit cycle, e.g. 7e-5 ↔ 3.4e-4 on the elephant example) and the result
/// depends on the parity of the iteration count.
enum class Optimiser {
  /// Proximal Adan (default): Adan on the differentiable rest of L_total, then the exact
  /// proximal step of the identity terms in Adan's own metric diag(denominator/lr) (a per-face
  /// group soft-threshold). Same objective, same minimisers (the fixed points are those of
  /// 0 ∈ ∇smooth + ∂identity, with Adan's m̂ for ∇smooth), but the faces whose optimum is the
  /// identity land on it exactly and stay, so the loss converges. Under reg_norm squared
  /// (smooth terms) it is the same as Adan.
  AdanProx,
  /// The released code: Adan on the whole L_total, the identity terms through their
  /// subgradient (the paper's reproduction; ends in the limit cycle above).
  Adan,
};

/// "adan_prox" / "adan". \throw InvalidInput naming `field` on another name.
Optimiser parse_optimiser(const std::string& name, const std::string& field = "optimiser");
std::string to_string(Optimiser optimiser);

/// A differentiable extra loss (e.g. the diffusion prior of DESIGN §1.4) added to L_total as is.
/// Return an undefined tensor to add nothing this iteration.
using PriorTerm = std::function<at::Tensor(const PriorInput&)>;

/// The resolved numbers of one edit (edit_spec.h produces them from a specification).
struct EditSettings {
  Normalisation normalisation;             ///< input frame → optimisation frame
  std::vector<int> region_faces;           ///< full-mesh face indices of the ROI (empty: all faces)
  std::vector<SurfaceHandle> handles;      ///< at least one; every handle's face inside the region
  std::vector<int> rigid_faces;            ///< rigidity mask (full-mesh faces)
  WeightSettings weights;
  double lambda_user = 50, lambda_boundary = 100;  ///< DESIGN §1.3
  RegNorm reg_norm = RegNorm::L2;
  Parameterisation parameterisation = Parameterisation::RotationStretch;
  /// false: L_reg is off (the paper's Fig. ablation_reg, "without the geometric regularizer").
  bool regulariser = true;
  BoundaryMode boundary = BoundaryMode::Soft;
  double learning_rate = 0.005, lr_decay = 0.0002;  ///< lr·10^(−lr_decay·iteration)
  Optimiser optimiser = Optimiser::AdanProx;
  /// The fold guard (docs/edit.md "Folds"): L_fold of eq. (fold_barrier) in L_total and a step
  /// that would fold a face (c_i ≤ 0) halved towards the last accepted iterate. Rotation-stretch
  /// only (the free and vertex ablations keep the reference's behaviour). false: the released
  /// code's model (with `optimiser: adan`, its dynamics byte for byte).
  bool fold_guard = true;
  double lambda_fold = 20;          ///< λ_fold, the barrier's weight in L_total
  double fold_epsilon = 0.5;        ///< ε of eq. (fold_barrier): where a face's barrier starts
  double fold_crease_epsilon = 0.5; ///< ε_crease: where a crease's barrier starts (k_e = ½: a right angle)
  std::string device = "cpu";              ///< where the prior's tensors live; geometry stays on the CPU
  PriorTerm prior;                         ///< optional extra loss (none: geometry-only)
};

/// The loss terms of one evaluation, all in the normalised frame except the handle errors.
struct LossTerms {
  int64_t iteration = 0;  ///< parameters' iteration count when evaluated
  double total = 0, user = 0, reg = 0, boundary = 0, prior = 0;  ///< unweighted (total is weighted)
  double fold = 0;                  ///< L_fold, unweighted (0 without the fold guard)
  int fold_active_faces = 0;        ///< faces inside the orientation barrier (c_i < ε)
  int fold_active_creases = 0;      ///< edges inside the crease barrier (k_e < ε_e)
  int refused_halvings = 0;         ///< times the step was halved before this evaluation (fold guard)
  double max_handle_error = 0;      ///< mesh units (input frame)
  double max_handle_error_pct = 0;  ///< % of the input's bounding-box diagonal
  double learning_rate = 0;
  double milliseconds = 0;          ///< wall time of the step
  int threads = 0;                  ///< CPU threads the step ran with (adaptive: core/threads.h)
  StageTimes stages;                ///< per-stage wall times of the step
};

class Edit {
 public:
  /// Builds the ROI sub-mesh (keeping the components that hold a handle), factors the Poisson
  /// system once and sets the parameters to the identity. `V` #V×3, `F` #F×3 in the input frame.
  /// \throw InvalidInput on an empty region, a handle outside it, `boundary: hard` without an ROI
  /// boundary, or device "cuda" without CUDA; \throw SolverError from the factorisation.
  Edit(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F, EditSettings settings);
  ~Edit();
  Edit(const Edit&) = delete;
  Edit& operator=(const Edit&) = delete;

  /// One iteration: losses at the current parameters, backward, one Adan step at the scheduled
  /// learning rate. Returns the terms evaluated before the update.
  LossTerms step();

  /// The loss terms at the current parameters (no update, no gradient).
  LossTerms evaluate();

  /// Iterations done.
  int64_t iteration() const { return iteration_; }

  /// Full mesh at the current parameters, input frame (#V×3). Outside-ROI rows are the input's.
  Eigen::MatrixXd vertices();
  /// Deformed ROI vertices at the current parameters, normalised frame [n_roi, 3] float64.
  at::Tensor roi_vertices_normalised();
  /// Current tracked handle points, input frame (#handles×3).
  Eigen::MatrixXd handle_positions();

  /// New targets for the handles (input frame, one per handle, in order). Only L_user's data
  /// changes: the parameters, the optimiser's state, the factorisation and the schedule go on,
  /// so the next step() continues from the current pose towards the new targets.
  /// \throw InvalidInput on a count mismatch or a non-finite target.
  void set_targets(const std::vector<Eigen::Vector3d>& targets);

  /// Starts from another edit's parameters (same ROI faces, same parameterisation), e.g. after a
  /// handle was added: the pose carries over, the optimiser's moments and the iteration count
  /// start afresh. \throw InvalidInput when the shapes differ.
  void restore_parameters(const DeformParameters& from);

  /// Faces whose normal points against its rest normal at the current parameters: the region's
  /// and its collar's (faces outside it with a corner on it), i.e. every face that can move, so
  /// the count is `dragd3d metrics`'s (flipped_faces.count).
  int flipped_faces();

  /// Whether the fold guard is on (EditSettings::fold_guard and a rotation-stretch edit).
  bool fold_guard() const { return guard_; }

  const SubMesh& roi() const { return roi_; }
  const FaceWeights& weights() const { return weights_; }
  const DeformParameters& parameters() const { return params_; }
  const EditSettings& settings() const { return settings_; }
  const SetupTimes& setup_times() const { return setup_times_; }
  /// True when the ROI has no boundary and a global translation is optimised (DESIGN §1.1).
  bool has_translation() const { return params_.translation.defined(); }

  /// Per-face R_i and S_i [m, 3, 3] at the current parameters (rotation-stretch only).
  at::Tensor face_rotations();
  at::Tensor face_stretches();

  /// The differentiable chain parameters → M → Poisson → vertices → losses, for any parameter
  /// tensors shaped like parameters() (finite-difference tests, line searches). All 0-d except
  /// V [n_roi, 3] and points [h, 3], normalised frame.
  struct LossTensors {
    at::Tensor V, points, user, reg, boundary, fold, prior, total;
    FoldStats fold_stats;
  };
  LossTensors losses(const DeformParameters& p, bool with_prior = true, StageTimes* times = nullptr);

 private:
  LossTerms terms_of(const LossTensors& f) const;
  // losses(); `proximal`: the identity terms enter value only (no gradient), as step() needs them
  // under Optimiser::AdanProx.
  // `accept`: p is params_, and a step not yet checked goes through the fold guard's refusal.
  LossTensors losses(const DeformParameters& p, bool with_prior, StageTimes* times, bool proximal, bool accept);
  // ROI vertices (normalised frame) of parameters `p`: the Poisson solve of their Jacobians, or
  // the rest positions plus the displacements (Parameterisation::Vertex).
  at::Tensor vertices_of(const DeformParameters& p);
  // The identity terms' proximal step after an Adan step at learning rate `lr`.
  void proximal_step(double lr);
  // The fold guard's step refusal: the ROI vertices of params_ once the last step (if not yet
  // checked) is accepted, halving it towards the parameters before it (Adan::previous) while it
  // flips a face;
  // `fold`, `stats`: L_fold and its stats at the accepted parameters.
  at::Tensor accepted_vertices(at::Tensor& fold, FoldStats& stats);
  // Checks a pending step outside step() (the accessors), so no caller sees a refused iterate.
  void settle();
  // A pin: a handle whose target is its rest point (within kPinTolerance of the diagonal).
  static bool is_pin(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F, const SurfaceHandle& h, double diagonal);
  // The Poisson solver of the ROI with the current pins held.
  std::shared_ptr<const PoissonSolver> make_solver() const;
  static constexpr double kPinTolerance = 1e-9;
  // The barrier over the ROI and its collar; `Vn` the full mesh in the normalised frame.
  FoldBarrier fold_barrier(const Eigen::MatrixXd& Vn, const Eigen::MatrixXi& F) const;

  EditSettings settings_;
  SetupTimes setup_times_;
  Eigen::MatrixXd V_input_;
  Eigen::MatrixXi F_input_;
  double diagonal_ = 1;
  SubMesh roi_;
  std::shared_ptr<const PoissonSolver> solver_;
  at::Tensor J_;  // [m, 3, 3] rest Jacobians
  FaceGraph graph_;
  FaceWeights weights_;
  at::Tensor rot_pair_w_, rot_face_w_, str_pair_w_, str_face_w_;  // regulariser coefficients
  at::Tensor bd_vertices_, bd_rest_, bd_face_w_;                   // L_bd data
  bool regulariser_ = true;  // L_reg is evaluated (EditSettings::regulariser, a parameterisation with R, S or T)
  at::Tensor rest_roi_, movable_;  // Parameterisation::Vertex: rest ROI vertices; hard boundary's [n, 1] mask
  bool proximal_ = false;  // Optimiser::AdanProx with reg_norm l2: the identity terms take proximal steps
  // Per parameter block (rotation, stretch; or free): the faces with an identity term and their
  // total weight u (λ_bd·L_bd's boundary-face weight + L_reg's identity weight), the proximal
  // step's data. Only these faces are stepped (often just the boundary faces).
  struct ProximalRows {
    std::vector<int64_t> rows;
    std::vector<double> u;
  };
  ProximalRows prox_rot_, prox_str_, prox_free_;
  at::Tensor handle_corners_, handle_bary_, handle_targets_;       // L_user data (normalised)
  std::vector<char> pinned_;                                       // per handle: a pin (held by the solve)
  at::Tensor full_rest_n_;                                         // [n, 3] normalised full mesh
  at::Tensor vertex_to_full_;
  DeformParameters params_;
  bool guard_ = false;        // the fold guard is on
  FoldBarrier fold_;
  bool step_pending_ = false;  // params_ hold a step not yet checked for folds
  int halvings_ = 0;           // halvings since the last evaluation reported them
  std::unique_ptr<Adan> optimizer_;
  int64_t iteration_ = 0;
};

}  // namespace dragd3d
