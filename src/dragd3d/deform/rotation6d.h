// The continuous 6-D rotation representation (Zhou et al. 2019, "On the Continuity of Rotation
// Representations in Neural Networks") that parameterises each ROI face's rotation (paper §3.1,
// DESIGN §1.2), with its exact reverse-mode derivative so fused per-face kernels need no autograd
// graph. Plain double arithmetic; no torch.
#pragma once

#include <Eigen/Core>

namespace dragd3d {

/// The 6-D vector of the identity rotation: (1,0,0, 0,1,0).
inline constexpr double kIdentityRotation6d[6] = {1, 0, 0, 0, 1, 0};

/// R from r6 = (a, b) (two 3-vectors): x = a/|a|, z = normalize(x × b), y = z × x, R = [x y z]
/// (columns). DESIGN §1.2, exactly this construction (the third column is built before the
/// second). Undefined (division by zero) when a = 0 or b ∥ a.
Eigen::Matrix3d rotation_from_6d(const double* r6);

/// Reverse mode of rotation_from_6d: given G = dℓ/dR (3×3), writes dℓ/dr6 to `g6` (6 values,
/// overwritten).
void rotation_from_6d_backward(const double* r6, const Eigen::Matrix3d& G, double* g6);

/// What the reverse mode needs of one forward evaluation, so a fused kernel builds the frame once
/// per face and iteration: R (column-major, i.e. the columns x, y, z; 9 values) followed by |a| and
/// |x × b| (11 values).
inline constexpr int kRotation6dCacheSize = 11;

/// rotation_from_6d that also writes the cache (`cache`: kRotation6dCacheSize values). Returns R,
/// bit-identical to rotation_from_6d.
Eigen::Matrix3d rotation_from_6d(const double* r6, double* cache);

/// rotation_from_6d_backward from a cache written by rotation_from_6d(r6, cache); bit-identical
/// to the uncached form.
void rotation_from_6d_backward_cached(const double* r6, const double* cache, const Eigen::Matrix3d& G, double* g6);

/// Symmetric S from s6 = (s00 s01 s02 s11 s12 s22). Identity: (1,0,0,1,0,1).
Eigen::Matrix3d stretch_from_6d(const double* s6);

/// Reverse mode of stretch_from_6d: off-diagonal entries collect G_ij + G_ji.
void stretch_from_6d_backward(const Eigen::Matrix3d& G, double* g6);

/// The 6-D vector of the identity stretch: (1,0,0,1,0,1).
inline constexpr double kIdentityStretch6d[6] = {1, 0, 0, 1, 0, 1};

}  // namespace dragd3d
