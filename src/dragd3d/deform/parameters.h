// The per-face deformation parameters of the ROI (paper §3.1, DESIGN §1.2) and the fused,
// differentiable map from them to the deformed Jacobians M_i = R_i S_i J_i fed to the Poisson
// solve. All float64 on the CPU: one pass over the faces in plain C++ (at::parallel_for) instead
// of dozens of tiny tensor ops per iteration.
#pragma once

#include <ATen/core/Tensor.h>

#include <string>

namespace dragd3d {

/// How a face's transformation is parameterised.
enum class Parameterisation {
  /// R (6-D rotation) · S (symmetric stretch, 6 numbers): the paper's model, the default.
  RotationStretch,
  /// A general 3×3 matrix T per face (initialised to I): the reference's ablation.
  Free,
  /// A displacement per ROI vertex, no Jacobians and no Poisson solve: the paper's "w/o Jacobian"
  /// ablation (§4: "if we optimize for vertex displacement directly, the mesh structure cannot be
  /// kept"). Eq. (geo_reg) has no R, S to act on, so L_reg is 0 and L_bd is its vertex term.
  Vertex,
};

/// "rotation_stretch" / "free" / "vertex". \throw InvalidInput on another name.
Parameterisation parse_parameterisation(const std::string& name);
std::string to_string(Parameterisation p);

/// The optimised tensors of one edit (float64 leaves with requires_grad).
/// RotationStretch: `rotation` [m, 6] (a, b of the 6-D representation), `stretch` [m, 6]
/// (s00 s01 s02 s11 s12 s22). Free: `free` [m, 9] (row-major T). `translation` [3] only for a
/// region without a boundary (DESIGN §1.1: whole-mesh edits), undefined otherwise. Vertex:
/// `displacement` [n, 3] per ROI vertex (normalised frame), no translation.
struct DeformParameters {
  Parameterisation kind = Parameterisation::RotationStretch;
  at::Tensor rotation, stretch, free, translation, displacement;
};

/// Identity parameters for `m` faces (DESIGN §1.2 initialisation); translation zero if requested.
/// Vertex: `m` is the number of ROI vertices and the displacements are zero.
DeformParameters identity_parameters(int64_t m, Parameterisation kind, bool with_translation);

/// M_i = R(r6_i) · S(s6_i) · J_i. `rotation` [m, 6], `stretch` [m, 6] float64, `J` [m, 3, 3]
/// float64 (constant, no gradient). Returns [m, 3, 3], differentiable w.r.t. rotation and stretch.
/// \throw InvalidInput on shapes, dtypes or devices other than CPU float64.
at::Tensor deformed_jacobians(const at::Tensor& rotation, const at::Tensor& stretch, const at::Tensor& J);

/// M_i = T_i · J_i for the free parameterisation. `T` [m, 9] row-major, `J` [m, 3, 3].
at::Tensor deformed_jacobians_free(const at::Tensor& T, const at::Tensor& J);

/// The deformed Jacobians of `p` (dispatches on p.kind).
at::Tensor deformed_jacobians(const DeformParameters& p, const at::Tensor& J);

/// Per-face rotation matrices R_i [m, 3, 3] of [m, 6] 6-D vectors (no gradient; for metrics).
at::Tensor rotation_matrices(const at::Tensor& rotation);
/// Per-face symmetric stretch matrices S_i [m, 3, 3] of [m, 6] vectors (no gradient).
at::Tensor stretch_matrices(const at::Tensor& stretch);

}  // namespace dragd3d
