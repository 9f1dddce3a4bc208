// The geometric losses of a DragD3D edit (paper §3.1, §3.3; DESIGN §1.3): the user-constraint
// loss on tracked surface-point handles, the regulariser of eq. (geo_reg) over the ROI's face
// adjacency, and the boundary loss. The per-face arithmetic is fused into custom autograd
// functions (plain C++ loops, float64, CPU) so an iteration costs a few passes over the faces
// instead of dozens of tensor ops.
#pragma once

#include <ATen/core/Tensor.h>

#include <Eigen/Core>
#include <string>

namespace dragd3d {

/// Norm used by the regulariser and the boundary loss's parameter terms.
enum class RegNorm {
  /// ‖x‖ (non-squared Frobenius norm of the raw parameter vectors): the released code, whose
  /// weights are the published defaults. Its gradient at x = 0 is taken as 0 (as torch.norm).
  L2,
  /// ‖x‖²: the paper's eq. (geo_reg) as printed.
  Squared,
};

/// "l2" / "squared". \throw InvalidInput naming `field` on another name.
RegNorm parse_reg_norm(const std::string& name, const std::string& field = "reg_norm");
std::string to_string(RegNorm norm);

/// Face adjacency across edges of a triangle set, as tensors for the fused regulariser.
/// Non-manifold edges connect every pair of their faces.
struct FaceGraph {
  at::Tensor pairs;      ///< [E, 2] int64, pairs(e, 0) < pairs(e, 1)
  at::Tensor offsets;    ///< [m + 1] int64 CSR offsets into `incidence`
  at::Tensor incidence;  ///< [2E] int64: e + 1 where the face is pairs(e, 0), −(e + 1) where pairs(e, 1)
  int64_t num_faces = 0;
  int64_t num_pairs() const;
};

/// Builds the face graph of `F` (#F×3).
FaceGraph face_graph(const Eigen::MatrixXi& F);

/// Σ_e w_e·n(P_i − P_j) + Σ_f u_f·n(P_f − p_ref), n = ‖·‖ or ‖·‖² (see RegNorm); the building
/// block of L_reg and L_bd. `P` [m, k] float64, k ∈ {3, 6, 9} (differentiable), `graph` over the same m faces,
/// `pair_weights` [E] (undefined: no neighbour term), `reference` [k] and `face_weights` [m]
/// (undefined: no identity term). Returns a 0-d tensor.
/// \throw InvalidInput on shapes, dtypes or non-CPU tensors.
at::Tensor difference_norm_loss(const at::Tensor& P, const FaceGraph& graph, const at::Tensor& pair_weights,
                                const at::Tensor& reference, const at::Tensor& face_weights, RegNorm norm);

/// The weights of one parameter block's terms in difference_norm_loss: `pair_weights` [E]
/// (undefined: no neighbour term), `reference` [k] and `face_weights` [m] (undefined: no
/// identity term).
struct DifferenceTerms {
  at::Tensor pair_weights, reference, face_weights;
};

/// difference_norm_loss(A, graph, a…) + difference_norm_loss(B, graph, b…) in one pass over the
/// edges and faces (and one CSR gather in the backward): L_reg of the rotation-stretch
/// parameterisation, A = rotation and B = stretch. `A`, `B` [m, k] float64 with the same k ∈ {3,
/// 6, 9}. Bit-identical to the sum of the two calls, value and gradients. Returns a 0-d tensor.
/// \throw InvalidInput as difference_norm_loss.
at::Tensor difference_norm_loss(const at::Tensor& A, const DifferenceTerms& a, const at::Tensor& B,
                                const DifferenceTerms& b, const FaceGraph& graph, RegNorm norm);

/// Tracked surface points Σ_c β_kc V[corner_kc]: `V` [n, 3] float64 (differentiable),
/// `corners` [h, 3] int64 (vertex indices into V), `barycentric` [h, 3] float64. Returns [h, 3].
at::Tensor handle_points(const at::Tensor& V, const at::Tensor& corners, const at::Tensor& barycentric);

/// L_user: mean over handles and coordinates of (point − target)². `points`, `targets` [h, 3].
at::Tensor user_loss(const at::Tensor& points, const at::Tensor& targets);

}  // namespace dragd3d
