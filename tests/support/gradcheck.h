// The one finite-difference gradient harness every operator and loss test uses (float64).
#pragma once

#include <ATen/core/Tensor.h>

#include <functional>
#include <string>

namespace dragd3d::test {

struct GradcheckOptions {
  double eps = 1e-6;         ///< central-difference step
  double rtol = 1e-6;        ///< tolerance on max|analytic − numeric| / max(|numeric|, atol_floor)
  double atol_floor = 1e-8;  ///< floor of the normaliser, for gradients that are ~0
  int max_entries = 400;     ///< check at most this many entries (evenly spread) per input
};

struct GradcheckResult {
  double max_abs_error = 0;
  double max_abs_numeric = 0;
  double rel_error = 0;
  int checked = 0;
  std::string report;  ///< worst entry, for the failure message
};

/// Compares d f(x)/d x from autograd with central differences, entry by entry. `f` must return a
/// scalar tensor; `x` a float64 leaf (its requires_grad is set here).
GradcheckResult gradcheck(const std::function<at::Tensor(const at::Tensor&)>& f, const at::Tensor& x,
                          const GradcheckOptions& options = {});

}  // namespace dragd3d::test
