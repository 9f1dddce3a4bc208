#include "dragd3d/diffusion/conv2d.h"

#include <ATen/ATen.h>
#include <ATen/Parallel.h>
#include <ATen/record_function.h>

#include <atomic>
#include <map>
#include <memory>
#include <mutex>
#include <stdexcept>
#include <tuple>
#include <unordered_map>

#include "dragd3d/diffusion/attention_backend.h"

#if DRAGD3D_HAVE_DNNL
#include <oneapi/dnnl/dnnl.hpp>
#endif

namespace dragd3d {

namespace {
std::atomic<bool> g_winograd{true};
}  // namespace

void set_winograd_convolutions(bool on) { g_winograd.store(on); }
bool winograd_convolutions() { return g_winograd.load() && diffusers::detail::winograd_available(); }

}  // namespace dragd3d

namespace dragd3d::diffusers {

namespace {

// Below this many output pixels the direct convolution stays: the per-call weight transform and
// the layout reorders eat what the Winograd arithmetic saves. Measured with diffusion_bench: the VAE
// encoder at 512² took 1.92-1.95 s with this bound, 1.99-2.01 s with 64² (its 512-channel
// convolutions at 64² too) and 2.72-2.78 s without Winograd; the SD 2.1 UNet at 64×64 latents
// gained nothing from 64², and lost a third from 32².
constexpr int64_t kWinogradMinPixels = 128 * 128;

#if DRAGD3D_HAVE_DNNL
using dnnl::memory;

/// One primitive per shape (oneDNN JIT-compiles each), or none where oneDNN has no Winograd kernel.
struct Primitive {
  dnnl::convolution_forward::primitive_desc pd;
  dnnl::convolution_forward conv;
};

dnnl::engine& cpu_engine() {
  static dnnl::engine engine(dnnl::engine::kind::cpu, 0);
  return engine;
}

using Shape = std::tuple<int64_t, int64_t, int64_t, int64_t, int64_t, bool>;  // B, C, H, W, O, bias

std::shared_ptr<const Primitive> primitive_for(const Shape& shape) {
  static std::mutex mutex;
  static std::map<Shape, std::shared_ptr<const Primitive>> cache;
  std::lock_guard lock(mutex);
  if (const auto it = cache.find(shape); it != cache.end()) return it->second;
  const auto [B, C, H, W, O, has_bias] = shape;
  const auto f32 = memory::data_type::f32;
  const memory::desc src({B, C, H, W}, f32, memory::format_tag::any);
  const memory::desc weights({O, C, 3, 3}, f32, memory::format_tag::any);
  const memory::desc bias = has_bias ? memory::desc({O}, f32, memory::format_tag::x) : memory::desc();
  const memory::desc dst({B, O, H, W}, f32, memory::format_tag::any);
  std::shared_ptr<const Primitive> p;
  try {
    const dnnl::convolution_forward::desc d(dnnl::prop_kind::forward_inference, dnnl::algorithm::convolution_winograd,
                                            src, weights, bias, dst, {1, 1}, {1, 1}, {1, 1});
    // A scratchpad per call (from LibTorch's allocator, below): calls of one primitive from two
    // threads (two server jobs) never share one.
    dnnl::primitive_attr attr;
    attr.set_scratchpad_mode(dnnl::scratchpad_mode::user);
    dnnl::convolution_forward::primitive_desc pd(d, attr, cpu_engine());
    p = std::make_shared<const Primitive>(Primitive{pd, dnnl::convolution_forward(pd)});
  } catch (const dnnl::error&) {
    // No Winograd kernel for this CPU or shape: remembered, so the caller falls back at once.
  }
  cache.emplace(shape, p);
  return p;
}

/// A oneDNN memory over a torch tensor's data in NCHW or NHWC order (the two layouts the models use).
memory user_memory(const at::Tensor& t) {
  const auto tag = t.is_contiguous(at::MemoryFormat::ChannelsLast) && !t.is_contiguous() ? memory::format_tag::nhwc
                                                                                         : memory::format_tag::nchw;
  return memory({{t.size(0), t.size(1), t.size(2), t.size(3)}, memory::data_type::f32, tag}, cpu_engine(), t.data_ptr());
}

/// A scratch buffer for `desc` from LibTorch's allocator (reused between calls, unlike a fresh mapping).
memory scratch(const memory::desc& desc, at::Tensor& owner) {
  owner = at::empty({static_cast<int64_t>((desc.get_size() + 3) / 4)}, at::kFloat);
  return memory(desc, cpu_engine(), owner.data_ptr());
}
#endif

}  // namespace

namespace detail {

bool winograd_available() {
#if DRAGD3D_HAVE_DNNL
  static const bool available = primitive_for(Shape{1, 16, 16, 16, 16, true}) != nullptr;
  return available;
#else
  return false;
#endif
}

at::Tensor winograd_conv3x3(const at::Tensor& x, const at::Tensor& weight, const at::Tensor& bias) {
#if DRAGD3D_HAVE_DNNL
  TORCH_CHECK(x.dim() == 4 && x.device().is_cpu() && x.scalar_type() == at::kFloat, "winograd_conv3x3: x must be [B, C, H, W] float32 on the CPU");
  TORCH_CHECK(weight.dim() == 4 && weight.size(1) == x.size(1) && weight.size(2) == 3 && weight.size(3) == 3 &&
                  weight.scalar_type() == at::kFloat && (!bias.defined() || bias.scalar_type() == at::kFloat),
              "winograd_conv3x3: weight must be [O, C, 3, 3] float32 with C = ", x.size(1), ", bias float32");
  // Seen by profilers and by diffusion_bench's FLOP counter (which counts the direct convolution's).
  RECORD_FUNCTION("dragd3d::winograd_conv3x3", std::vector<c10::IValue>({x, weight}));
  const int64_t B = x.size(0), C = x.size(1), H = x.size(2), W = x.size(3), O = weight.size(0);
  const auto p = primitive_for(Shape{B, C, H, W, O, bias.defined()});
  if (!p) throw std::runtime_error("winograd_conv3x3: oneDNN has no Winograd kernel for this CPU and shape");
  const auto channels_last = x.is_contiguous(at::MemoryFormat::ChannelsLast) && !x.is_contiguous();
  const auto xc = channels_last ? x : x.contiguous();
  const auto wc = weight.contiguous();  // OIHW
  auto out = at::empty({B, O, H, W}, x.options().memory_format(channels_last ? at::MemoryFormat::ChannelsLast
                                                                             : at::MemoryFormat::Contiguous));
  at::internal::lazy_init_num_threads();  // oneDNN's OpenMP team follows this thread's LibTorch count
  dnnl::stream stream(cpu_engine());
  memory x_mem = user_memory(xc), out_mem = user_memory(out);
  memory w_mem({{O, C, 3, 3}, memory::data_type::f32, memory::format_tag::oihw}, cpu_engine(), wc.data_ptr());
  at::Tensor src_buf, w_buf, dst_buf;
  memory src = x_mem, dst = out_mem;
  if (p->pd.src_desc() != x_mem.get_desc()) {
    src = scratch(p->pd.src_desc(), src_buf);
    dnnl::reorder(x_mem, src).execute(stream, x_mem, src);
  }
  memory w = scratch(p->pd.weights_desc(), w_buf);
  dnnl::reorder(w_mem, w).execute(stream, w_mem, w);
  if (p->pd.dst_desc() != out_mem.get_desc()) dst = scratch(p->pd.dst_desc(), dst_buf);
  std::unordered_map<int, memory> args{{DNNL_ARG_SRC, src}, {DNNL_ARG_WEIGHTS, w}, {DNNL_ARG_DST, dst}};
  at::Tensor bc;
  if (bias.defined()) {
    bc = bias.contiguous();
    args.emplace(DNNL_ARG_BIAS, memory({{O}, memory::data_type::f32, memory::format_tag::x}, cpu_engine(), bc.data_ptr()));
  }
  at::Tensor scratchpad_buf;
  args.emplace(DNNL_ARG_SCRATCHPAD, scratch(p->pd.scratchpad_desc(), scratchpad_buf));
  p->conv.execute(stream, args);
  if (dst != out_mem) dnnl::reorder(dst, out_mem).execute(stream, dst, out_mem);
  stream.wait();
  return out;
#else
  (void)x, (void)weight, (void)bias;
  throw std::runtime_error("winograd_conv3x3: built without oneDNN (libdnnl-dev)");
#endif
}

}  // namespace detail

at::Tensor conv2d(const torch::nn::Conv2d& layer, const at::Tensor& x) {
  const auto& o = layer->options;
  const auto& w = layer->weight;
  const auto& b = layer->bias;
  const bool needs_grad = at::GradMode::is_enabled() &&
                          (x.requires_grad() || w.requires_grad() || (b.defined() && b.requires_grad()));
  const auto is = [](const torch::ExpandingArray<2>& a, int64_t v) { return (*a)[0] == v && (*a)[1] == v; };
  const auto* padding = c10::get_if<torch::ExpandingArray<2>>(&o.padding());
  if (!needs_grad && x.dim() == 4 && x.device().is_cpu() && x.scalar_type() == at::kFloat &&
      w.scalar_type() == at::kFloat && x.size(2) * x.size(3) >= kWinogradMinPixels && is(o.kernel_size(), 3) &&
      is(o.stride(), 1) && is(o.dilation(), 1) && padding && is(*padding, 1) && o.groups() == 1 &&
      c10::holds_alternative<torch::enumtype::kZeros>(o.padding_mode()) && winograd_convolutions()) {
#if DRAGD3D_HAVE_DNNL
    if (primitive_for(Shape{x.size(0), x.size(1), x.size(2), x.size(3), w.size(0), b.defined()}))
      return detail::winograd_conv3x3(x, w, b);
#endif
  }
  return layer.ptr()->forward(x);
}

}  // namespace dragd3d::diffusers
