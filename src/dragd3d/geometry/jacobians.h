// Face Jacobians of a mesh: J_f = Vᵀ∇_fᵀ (3×3, row r = the gradient of coordinate r on face f;
// rank 2, columns in the face plane).
//
// Layout of a "Jacobian stack" (here and in poisson.h): a 3m×3 row-major matrix whose rows
// 3f..3f+2 are J_f — the same memory as a contiguous [m, 3, 3] tensor.
#pragma once

#include <Eigen/Core>

#include "dragd3d/geometry/operators.h"

namespace dragd3d {

/// m 3×3 matrices stacked vertically; rows 3f..3f+2 are face f's matrix.
using JacobianStack = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>;

/// Face Jacobians J_f = Vᵀ∇_fᵀ of positions `V` (#V×3) with gradient operator `G` (3m×n).
JacobianStack face_jacobians(const SparseMatrixd& G, const Eigen::MatrixXd& V);

/// Face Jacobians of (V, F), building ∇ on the way.
JacobianStack face_jacobians(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F);

}  // namespace dragd3d
