#include "dragd3d/diffusion/interrupt_point.h"

#include <torch/torch.h>

#include "dragd3d/core/interrupt.h"

namespace dragd3d {

namespace {

struct InterruptPoint : torch::autograd::Function<InterruptPoint> {
  static at::Tensor forward(torch::autograd::AutogradContext*, const at::Tensor& x) { return x; }
  static torch::autograd::variable_list backward(torch::autograd::AutogradContext*,
                                                 torch::autograd::variable_list grad) {
    throw_if_interrupted();
    return grad;
  }
};

}  // namespace

at::Tensor interrupt_point(const at::Tensor& x) {
  throw_if_interrupted();
  if (torch::GradMode::is_enabled() && x.requires_grad()) return InterruptPoint::apply(x);
  return x;
}

}  // namespace dragd3d
