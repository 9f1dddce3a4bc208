#include "dragd3d/deform/adan.h"

#include <ATen/Parallel.h>
#include <torch/torch.h>

#include <cmath>

namespace dragd3d {

Adan::Adan(std::vector<torch::Tensor> params, AdanOptions defaults)
    : torch::optim::Optimizer({torch::optim::OptimizerParamGroup(std::move(params))},
                              std::make_unique<AdanOptions>(defaults)) {}

void Adan::set_learning_rate(double lr) {
  for (auto& group : param_groups()) static_cast<AdanOptions&>(group.options()).lr(lr);
}

double adan_learning_rate(double lr, int64_t iteration, double decay) {
  return lr * std::pow(10.0, -decay * static_cast<double>(iteration));
}

torch::Tensor Adan::step(LossClosure closure) {
  torch::Tensor loss;
  if (closure) {
    torch::AutoGradMode enable(true);
    loss = closure();
  }
  torch::NoGradGuard no_grad;
  ++step_;
  const double k = static_cast<double>(step_);
  for (auto& group : param_groups()) {
    const auto& o = static_cast<const AdanOptions&>(group.options());
    const double b1 = o.beta1(), b2 = o.beta2(), b3 = o.beta3(), eps = o.eps(), lr = o.lr(),
                 wd = o.weight_decay();
    const double bc1 = 1 - std::pow(b1, k), bc2 = 1 - std::pow(b2, k), bc3 = 1 - std::pow(b3, k);
    const double sqrt_bc3 = std::sqrt(bc3);
    for (auto& p : group.params()) {
      if (!p.grad().defined()) continue;
      const torch::Tensor g = p.grad();
      State& s = states_[p.unsafeGetTensorImpl()];
      if (!s.m.defined()) {
        s.m = torch::zeros_like(p, torch::MemoryFormat::Contiguous);
        s.v = torch::zeros_like(p, torch::MemoryFormat::Contiguous);
        s.n = torch::zeros_like(p, torch::MemoryFormat::Contiguous);
        s.previous_grad = g.detach().clone(torch::MemoryFormat::Contiguous);
      }
      const bool fused = p.device().is_cpu() && p.scalar_type() == torch::kFloat64 && p.is_contiguous() &&
                         g.is_contiguous() && g.scalar_type() == torch::kFloat64;
      if (fused) {
        double* th = p.data_ptr<double>();
        const double* gr = g.data_ptr<double>();
        double* m = s.m.data_ptr<double>();
        double* v = s.v.data_ptr<double>();
        double* n = s.n.data_ptr<double>();
        double* pg = s.previous_grad.data_ptr<double>();
        const double inv_bc1 = 1 / bc1, b2_over_bc2 = b2 / bc2, inv_sqrt_bc3 = 1 / sqrt_bc3,
                     inv_decay = 1 / (1 + lr * wd);
        at::parallel_for(0, p.numel(), 4096, [&](int64_t begin, int64_t end) {
        for (int64_t i = begin; i < end; ++i) {
          const double gi = gr[i], diff = gi - pg[i];
          m[i] = b1 * m[i] + (1 - b1) * gi;
          v[i] = b2 * v[i] + (1 - b2) * diff;
          const double u = gi + b2 * diff;
          n[i] = b3 * n[i] + (1 - b3) * u * u;
          const double denom = std::sqrt(n[i]) * inv_sqrt_bc3 + eps;
          const double update = (m[i] * inv_bc1 + v[i] * b2_over_bc2) / denom;
          th[i] = (th[i] - lr * update) * inv_decay;
          pg[i] = gi;
        }
        });
      } else {
        const torch::Tensor diff = g - s.previous_grad;
        s.m.mul_(b1).add_(g, 1 - b1);
        s.v.mul_(b2).add_(diff, 1 - b2);
        const torch::Tensor u = g + b2 * diff;
        s.n.mul_(b3).addcmul_(u, u, 1 - b3);
        const torch::Tensor denom = s.n.sqrt() / sqrt_bc3 + eps;
        const torch::Tensor update = (s.m / bc1 + b2 * s.v / bc2) / denom;
        p.add_(update, -lr);
        if (wd != 0) p.div_(1 + lr * wd);
        s.previous_grad.copy_(g);
      }
    }
  }
  return loss;
}

}  // namespace dragd3d
