#include "support/gradcheck.h"

#include <torch/torch.h>

#include <algorithm>
#include <cmath>
#include <sstream>

namespace dragd3d::test {

GradcheckResult gradcheck(const std::function<at::Tensor(const at::Tensor&)>& f, const at::Tensor& x0,
                          const GradcheckOptions& o) {
  TORCH_CHECK(x0.scalar_type() == torch::kFloat64, "gradcheck: x must be float64");
  torch::Tensor x = x0.detach().clone().set_requires_grad(true);
  torch::Tensor y = f(x);
  TORCH_CHECK(y.numel() == 1, "gradcheck: f must return a scalar");
  torch::Tensor analytic = torch::autograd::grad({y}, {x}, {}, false, false, true)[0];
  if (!analytic.defined()) analytic = torch::zeros_like(x);
  analytic = analytic.contiguous().view(-1);

  const int64_t n = x.numel();
  const int64_t step = std::max<int64_t>(1, n / std::max(1, o.max_entries));
  GradcheckResult r;
  torch::NoGradGuard no_grad;
  torch::Tensor xf = x.detach().clone().contiguous();
  auto* data = xf.data_ptr<double>();
  double worst = -1;
  for (int64_t i = 0; i < n; i += step) {
    const double keep = data[i];
    data[i] = keep + o.eps;
    const double fp = f(xf).item<double>();
    data[i] = keep - o.eps;
    const double fm = f(xf).item<double>();
    data[i] = keep;
    const double numeric = (fp - fm) / (2 * o.eps);
    const double a = analytic[i].item<double>();
    const double err = std::abs(a - numeric);
    r.max_abs_numeric = std::max(r.max_abs_numeric, std::abs(numeric));
    if (err > worst) {
      worst = err;
      std::ostringstream s;
      s << "worst entry " << i << ": analytic " << a << ", numeric " << numeric;
      r.report = s.str();
    }
    r.max_abs_error = std::max(r.max_abs_error, err);
    ++r.checked;
  }
  r.rel_error = r.max_abs_error / std::max(r.max_abs_numeric, o.atol_floor);
  return r;
}

}  // namespace dragd3d::test
