#include "dragd3d/deform/adan.h"

#include <ATen/Parallel.h>
#include <torch/torch.h>

#include <Eigen/Core>
#include <algorithm>
#include <cmath>

#include "dragd3d/core/check.h"

namespace dragd3d {

Adan::Adan(std::vector<torch::Tensor> params, AdanOptions defaults)
    : torch::optim::Optimizer({torch::optim::OptimizerParamGroup(std::move(params))},
                              std::make_unique<AdanOptions>(defaults)) {}

void Adan::zero_grad() {
  for (auto& group : param_groups())
    for (auto& p : group.params())
      if (p.grad().defined()) p.mutable_grad().reset();
}

void Adan::set_learning_rate(double lr) {
  for (auto& group : param_groups()) static_cast<AdanOptions&>(group.options()).lr(lr);
}

double adan_learning_rate(double lr, int64_t iteration, double decay) {
  return lr * std::pow(10.0, -decay * static_cast<double>(iteration));
}

torch::Tensor Adan::denominator(const torch::Tensor& p) const {
  const auto it = states_.find(p.unsafeGetTensorImpl());
  DRAGD3D_CHECK(it != states_.end() && it->second.n.defined(), "Adan::denominator: the parameter has not been stepped");
  const auto& o = static_cast<const AdanOptions&>(param_groups().front().options());
  const double bc3 = 1 - std::pow(o.beta3(), static_cast<double>(step_));
  torch::NoGradGuard no_grad;
  return it->second.n.sqrt() / std::sqrt(bc3) + o.eps();
}

void Adan::denominator_rows(const torch::Tensor& p, const std::vector<int64_t>& rows, double* out) const {
  const auto it = states_.find(p.unsafeGetTensorImpl());
  DRAGD3D_CHECK(it != states_.end() && it->second.n.defined(),
                "Adan::denominator_rows: the parameter has not been stepped");
  const torch::Tensor& n = it->second.n;
  DRAGD3D_CHECK(n.device().is_cpu() && n.scalar_type() == torch::kFloat64 && n.is_contiguous() && n.dim() >= 1,
                "Adan::denominator_rows: needs a contiguous CPU float64 parameter");
  const auto& o = static_cast<const AdanOptions&>(param_groups().front().options());
  const double sqrt_bc3 = std::sqrt(1 - std::pow(o.beta3(), static_cast<double>(step_))), eps = o.eps();
  const int64_t k = n.numel() / n.size(0);
  const double* pn = n.data_ptr<double>();
  for (size_t r = 0; r < rows.size(); ++r) {
    DRAGD3D_CHECK(rows[r] >= 0 && rows[r] < n.size(0), "Adan::denominator_rows: row {} is out of range", rows[r]);
    for (int64_t j = 0; j < k; ++j) out[k * r + j] = std::sqrt(pn[k * rows[r] + j]) / sqrt_bc3 + eps;
  }
}

torch::Tensor Adan::previous(const torch::Tensor& p) const {
  const auto it = states_.find(p.unsafeGetTensorImpl());
  if (it == states_.end() || it->second.previous_step != step_) return {};
  return it->second.previous_param;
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
      if (keep_previous_) {
        if (!s.previous_param.defined()) s.previous_param = torch::empty_like(p, torch::MemoryFormat::Contiguous);
        s.previous_step = step_;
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
        double* pp = keep_previous_ ? s.previous_param.data_ptr<double>() : nullptr;
        const double inv_bc1 = 1 / bc1, b2_over_bc2 = b2 / bc2, inv_sqrt_bc3 = 1 / sqrt_bc3,
                     inv_decay = 1 / (1 + lr * wd);
        // Eigen array expressions: the same operations in the same order as the scalar update
        // (bit-identical), but vectorised (a scalar std::sqrt cannot be, under math-errno), in
        // blocks that stay in L1 across the five passes.
        using Arr = Eigen::Map<Eigen::ArrayXd>;
        using CArr = Eigen::Map<const Eigen::ArrayXd>;
        at::parallel_for(0, p.numel(), 8192, [&](int64_t begin, int64_t end) {
          constexpr int64_t kBlock = 512;
          for (int64_t s0 = begin; s0 < end; s0 += kBlock) {
            const Eigen::Index len = static_cast<Eigen::Index>(std::min(kBlock, end - s0));
            const CArr G(gr + s0, len);
            Arr M(m + s0, len), V(v + s0, len), N(n + s0, len), TH(th + s0, len), PG(pg + s0, len);
            if (pp) Arr(pp + s0, len) = TH;
            M = b1 * M + (1 - b1) * G;
            V = b2 * V + (1 - b2) * (G - PG);
            N = b3 * N + (1 - b3) * (G + b2 * (G - PG)) * (G + b2 * (G - PG));
            TH = (TH - lr * ((M * inv_bc1 + V * b2_over_bc2) / (N.sqrt() * inv_sqrt_bc3 + eps))) * inv_decay;
            PG = G;
          }
        });
      } else {
        if (keep_previous_) s.previous_param.copy_(p);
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
