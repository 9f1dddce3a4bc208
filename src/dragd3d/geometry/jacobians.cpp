#include "dragd3d/geometry/jacobians.h"

#include "dragd3d/core/check.h"

namespace dragd3d {

JacobianStack face_jacobians(const SparseMatrixd& G, const Eigen::MatrixXd& V) {
  DRAGD3D_CHECK(G.cols() == V.rows() && V.cols() == 3 && G.rows() % 3 == 0,
                "face_jacobians: G is {}×{} but V is {}×{}", G.rows(), G.cols(), V.rows(), V.cols());
  // (∇V)(3f+k, r) = ∂x_r/∂x_k on face f = J_f(r, k): each face's 3×3 block is J_fᵀ.
  const Eigen::MatrixXd GV = G * V;
  const Eigen::Index m = G.rows() / 3;
  JacobianStack J(3 * m, 3);
  for (Eigen::Index f = 0; f < m; ++f) J.block<3, 3>(3 * f, 0) = GV.block<3, 3>(3 * f, 0).transpose();
  return J;
}

JacobianStack face_jacobians(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F) {
  return face_jacobians(gradient_operator(V, F), V);
}

}  // namespace dragd3d
