#include "dragd3d/diffusion/linear.h"

#include <ATen/ATen.h>
#include <ATen/Context.h>
#include <torch/nn/modules/linear.h>

#include "dragd3d/diffusion/attention_backend.h"

#include <atomic>

namespace dragd3d {

namespace {
std::atomic<bool> g_onednn_products{true};
}  // namespace

void set_onednn_products(bool on) { g_onednn_products.store(on); }
bool onednn_products() { return g_onednn_products.load() && at::hasMKLDNN(); }

}  // namespace dragd3d

namespace dragd3d::diffusers {

namespace detail {

at::Tensor linear_as_1x1_convolution(const at::Tensor& x, const at::Tensor& weight, const at::Tensor& bias) {
  const int64_t C = x.size(-1), Cout = weight.size(0);
  const auto xc = x.contiguous();
  const int64_t N = C > 0 ? xc.numel() / C : 0;
  // Row n of x is pixel (n, 0) of a channels-last image: strides (N·C, 1, C, C).
  const auto image = xc.as_strided({1, C, N, 1}, {N * C, 1, C, C});
  auto y = at::conv2d(image, weight.contiguous().view({Cout, C, 1, 1}), bias);  // [1, Cout, N, 1]
  auto rows = y.permute({0, 2, 3, 1});                                          // [1, N, 1, Cout]
  auto sizes = x.sizes().vec();
  sizes.back() = Cout;
  // oneDNN hands back a channels-last output, so this is a view; reshape copies otherwise.
  return rows.reshape(sizes);
}

}  // namespace detail

at::Tensor linear(const torch::nn::Linear& layer, const at::Tensor& x) {
  const auto& w = layer->weight;
  const auto& b = layer->bias;
  const bool needs_grad = at::GradMode::is_enabled() &&
                          (x.requires_grad() || w.requires_grad() || (b.defined() && b.requires_grad()));
  if (onednn_products() && !needs_grad && x.device().is_cpu() && x.dim() >= 1 &&
      x.scalar_type() == at::kFloat && w.scalar_type() == at::kFloat && x.numel() > 0)
    return detail::linear_as_1x1_convolution(x, w, b);
  return at::linear(x, w, b);  // what LinearImpl::forward calls
}

}  // namespace dragd3d::diffusers
