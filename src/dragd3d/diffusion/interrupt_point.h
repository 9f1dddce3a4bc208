// A check point of the stop flag (core/interrupt.h) inside the networks: before each resnet and
// transformer block in the forward pass, and, where autograd records the block, again when the
// backward pass reaches it. One block of the SD VAE encoder at 512² takes seconds on a CPU, so
// checking between blocks honours Ctrl-C within one or two seconds even inside one iteration.
#pragma once

#include <ATen/core/Tensor.h>

namespace dragd3d {

/// Throws Interrupted (core/interrupt.h) when a stop was asked for in an InterruptibleScope;
/// returns `x` (an alias of it, through an identity autograd node whose backward checks again,
/// when autograd records `x`). The values are unchanged.
at::Tensor interrupt_point(const at::Tensor& x);

}  // namespace dragd3d
