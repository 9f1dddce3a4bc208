// The Poisson solve as a LibTorch autograd function, so gradients flow from vertex positions
// back to the target Jacobians (backward = one more solve with the same factor).
#pragma once

#include <ATen/core/Tensor.h>
#include <memory>

#include "dragd3d/geometry/poisson.h"

namespace dragd3d {

/// V = poisson_solve(solver, M): `M` [m, 3, 3] float64 (CPU; other devices are moved to the CPU
/// and the result moved back), differentiable. Returns [n, 3] float64.
/// \throw InvalidInput when M's shape, dtype or m does not match the solver.
at::Tensor poisson_solve(const std::shared_ptr<const PoissonSolver>& solver, const at::Tensor& M);

}  // namespace dragd3d
