// The rasterize() autograd function: visibility + perspective-correct barycentrics forward,
// barycentric gradients to clip space backward (CPU kernels, or CUDA ones with DRAGD3D_CUDA).
#include "dragd3d/render/rasterize.h"

#include <ATen/ATen.h>
#include <torch/csrc/autograd/custom_function.h>

#include "dragd3d/render/op_checks.h"
#include "dragd3d/render/rasterize_kernels.h"

namespace dragd3d {

namespace {

using torch::autograd::AutogradContext;
using torch::autograd::variable_list;

class RasterizeFunction : public torch::autograd::Function<RasterizeFunction> {
 public:
  static at::Tensor forward(AutogradContext* ctx, const at::Tensor& clip, const at::Tensor& tri, int64_t height,
                            int64_t width) {
    at::Tensor rast = at::empty({clip.size(0), height, width, 4}, clip.options());
    if (clip.is_cuda()) {
#ifdef DRAGD3D_HAVE_CUDA
      detail::rasterize_forward_cuda(clip, tri, rast);
#else
      throw InvalidInput("rasterize: clip is on CUDA but dragd3d was built without DRAGD3D_CUDA");
#endif
    } else {
      detail::rasterize_forward_cpu(clip, tri, rast);
    }
    ctx->save_for_backward({clip, tri, rast});
    return rast;
  }

  static variable_list backward(AutogradContext* ctx, variable_list grad_outputs) {
    const auto saved = ctx->get_saved_variables();
    const at::Tensor& clip = saved[0];
    const at::Tensor& tri = saved[1];
    const at::Tensor& rast = saved[2];
    at::Tensor grad = grad_outputs[0].contiguous();
    at::Tensor grad_clip = at::zeros_like(clip);
    if (clip.is_cuda()) {
#ifdef DRAGD3D_HAVE_CUDA
      detail::rasterize_backward_cuda(clip, tri, rast, grad, grad_clip);
#endif
    } else {
      detail::rasterize_backward_cpu(clip, tri, rast, grad, grad_clip);
    }
    return {grad_clip, at::Tensor(), at::Tensor(), at::Tensor()};
  }
};

}  // namespace

bool rasterize_has_cuda() {
#ifdef DRAGD3D_HAVE_CUDA
  return true;
#else
  return false;
#endif
}

at::Tensor rasterize(const at::Tensor& clip, const at::Tensor& tri, int height, int width) {
  detail::check_shape("rasterize", "clip", clip, {-1, -1, 4}, "[B, V, 4]");
  detail::check_floating("rasterize", "clip", clip);
  detail::check_shape("rasterize", "tri", tri, {-1, 3}, "[F, 3]");
  DRAGD3D_CHECK(tri.scalar_type() == at::kInt || tri.scalar_type() == at::kLong,
                "rasterize: tri must be int32 or int64, got {}", std::string(c10::toString(tri.scalar_type())));
  DRAGD3D_CHECK(height > 0 && width > 0, "rasterize: image size must be positive, got {}x{}", width, height);
  DRAGD3D_CHECK(tri.size(0) < (int64_t{1} << 24), "rasterize: at most 2^24 faces, got {}", tri.size(0));
  at::Tensor tri64 = tri.to(clip.device(), at::kLong).contiguous();
  if (tri64.numel() > 0) {
    const int64_t lo = tri64.min().item<int64_t>(), hi = tri64.max().item<int64_t>();
    DRAGD3D_CHECK(lo >= 0 && hi < clip.size(1), "rasterize: tri indexes vertex {} but clip has {} vertices",
                  lo < 0 ? lo : hi, clip.size(1));
  }
  return RasterizeFunction::apply(clip.contiguous(), tri64, height, width);
}

at::Tensor transform_to_clip(const at::Tensor& V, const at::Tensor& mvp) {
  detail::check_shape("transform_to_clip", "V", V, {-1, 3}, "[n, 3]");
  detail::check_shape("transform_to_clip", "mvp", mvp, {-1, 4, 4}, "[B, 4, 4]");
  detail::check_same("transform_to_clip", "mvp", mvp, V, "V");
  const at::Tensor Vh = at::cat({V, at::ones({V.size(0), 1}, V.options())}, 1);  // [n, 4]
  return at::matmul(Vh.unsqueeze(0), mvp.transpose(1, 2));                        // [B, n, 4]
}

}  // namespace dragd3d
