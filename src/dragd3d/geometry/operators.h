// Differential operators on a triangle mesh (paper §3.1, Neural Jacobian Fields): the per-face
// gradient ∇, the face-area mass A and the cotangent Laplacian L = ∇ᵀA∇. Double precision.
//
// Layout: ∇ is 3m×n with row 3f+k = ∂/∂x_k on face f (interleaved per face, unlike igl::grad's
// [all x; all y; all z], so one face's three rows are contiguous).
#pragma once

#include <Eigen/Core>
#include <Eigen/SparseCore>

namespace dragd3d {

using SparseMatrixd = Eigen::SparseMatrix<double>;

/// Per-face gradient operator ∇ (3m×n): for a piecewise-linear scalar field u on the vertices,
/// (∇u)[3f+k] is its constant gradient's k-th component on face f.
/// `V` #V×3 positions, `F` #F×3 triangles.
/// \throw InvalidInput on bad shapes, out-of-range indices or a zero-area face.
SparseMatrixd gradient_operator(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F);

/// Face areas (#F).
Eigen::VectorXd face_areas(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F);

/// Unit face normals (#F×3), counter-clockwise orientation.
Eigen::MatrixXd face_normals(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F);

/// Mass A = diag(face area), each area repeated for the 3 gradient components (3m, diagonal).
Eigen::VectorXd mass_matrix_diagonal(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F);

/// Cotangent Laplacian L = ∇ᵀA∇ (n×n, symmetric positive semi-definite; rows sum to 0).
/// Sign convention: positive diagonal.
SparseMatrixd cotangent_laplacian(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F);

}  // namespace dragd3d
