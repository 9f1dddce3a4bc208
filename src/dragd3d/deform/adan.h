// Adan (Xie et al. 2022, "Adan: Adaptive Nesterov Momentum Algorithm for Faster Optimizing Deep
// Models") as a torch::optim::Optimizer: the optimiser of the released DragD3D code (DESIGN §1.6:
// β = (0.98, 0.92, 0.99), ε = 1e-8, no weight decay, lr 0.005).
//
// Per parameter, with g_k the gradient and k counted from 1 (the first step takes g_0 := g_1):
//   m_k = β1 m + (1−β1) g_k,  v_k = β2 v + (1−β2)(g_k − g_{k−1}),
//   n_k = β3 n + (1−β3)(g_k + β2 (g_k − g_{k−1}))²,
//   θ ← (θ − lr · (m_k/(1−β1^k) + β2 v_k/(1−β2^k)) / (√(n_k/(1−β3^k)) + ε)) / (1 + lr·wd).
// The betas are the "1 − β" of the paper's notation, as in the authors' implementation.
// CPU float64 contiguous parameters take a fused loop; anything else uses tensor ops.
#pragma once

#include <torch/optim/optimizer.h>

#include <map>
#include <memory>
#include <tuple>
#include <vector>

namespace dragd3d {

struct AdanOptions : public torch::optim::OptimizerCloneableOptions<AdanOptions> {
  AdanOptions(double lr = 0.005) : lr_(lr) {}  // NOLINT(google-explicit-constructor)
  TORCH_ARG(double, lr);
  TORCH_ARG(double, beta1) = 0.98;
  TORCH_ARG(double, beta2) = 0.92;
  TORCH_ARG(double, beta3) = 0.99;
  TORCH_ARG(double, eps) = 1e-8;
  TORCH_ARG(double, weight_decay) = 0;

 public:
  double get_lr() const override { return lr(); }
  void set_lr(const double lr) override { this->lr(lr); }
};

class Adan : public torch::optim::Optimizer {
 public:
  explicit Adan(std::vector<torch::Tensor> params, AdanOptions defaults = {});

  /// One Adan step over every parameter with a gradient. The closure, if given, is called first
  /// (with grad enabled) and its loss returned.
  torch::Tensor step(LossClosure closure = nullptr) override;

  /// Drops every parameter's gradient (undefined, as PyTorch's zero_grad(set_to_none=True)): the
  /// next backward then hands its gradient over instead of adding it to a zeroed buffer (one
  /// memset and one add per parameter less per iteration; the same values). Hides the base
  /// class's zero_grad, which zero-fills.
  void zero_grad();

  /// Sets the learning rate of every parameter group.
  void set_learning_rate(double lr);

  /// Steps taken so far.
  int64_t steps() const { return step_; }

  /// The denominator √(n_k/(1−β3^k)) + ε of `p`'s last step (same shape as p): the step was
  /// lr·(…)/denominator, i.e. Adan preconditions with the metric diag(denominator/lr). The
  /// proximal steps of edit.h take their metric from it. \throw InvalidInput when p has not
  /// been stepped.
  torch::Tensor denominator(const torch::Tensor& p) const;

  /// The same denominator at some rows only: `p` seen as [rows, k] (k = p.numel() / p.size(0)),
  /// out[k·r + j] = denominator(p)[rows[r]][j], bit-equal to denominator() (the same IEEE
  /// operations) without a pass over the whole parameter. Needs a CPU float64 p.
  /// \throw InvalidInput when p has not been stepped.
  void denominator_rows(const torch::Tensor& p, const std::vector<int64_t>& rows, double* out) const;

  /// Whether step() keeps each parameter's values from before it (default false): written in
  /// the same pass as the update, so a caller that may take a step back (the fold guard) needs
  /// no copy of its own.
  void keep_previous(bool keep) { keep_previous_ = keep; }
  /// `p` as it was before the last step(), or undefined when that step did not change it (no
  /// gradient) or keep_previous is off.
  torch::Tensor previous(const torch::Tensor& p) const;

 private:
  struct State {
    torch::Tensor m, v, n, previous_grad, previous_param;
    int64_t previous_step = -1;  // the step that wrote previous_param
  };
  std::map<const void*, State> states_;
  int64_t step_ = 0;
  bool keep_previous_ = false;
};

/// The released code's schedule: lr · 10^(−decay·iteration) at 0-based `iteration`
/// (decay 0.0002 by default).
double adan_learning_rate(double lr, int64_t iteration, double decay = 0.0002);

}  // namespace dragd3d
