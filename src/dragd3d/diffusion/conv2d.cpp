#include "dragd3d/diffusion/conv2d.h"

#include <ATen/ATen.h>
#include <ATen/Parallel.h>
#include <ATen/record_function.h>
#include <torch/csrc/autograd/custom_function.h>

#include <atomic>
#include <map>
#include <memory>
#include <mutex>
#include <stdexcept>
#include <tuple>
#include <unordered_map>
#include <utility>

#include "dragd3d/diffusion/attention_backend.h"

#if DRAGD3D_HAVE_DNNL
#include <oneapi/dnnl/dnnl.hpp>
#endif

namespace dragd3d {

namespace {
std::atomic<bool> g_winograd{true};
std::atomic<bool> g_winograd_gradients{true};
}  // namespace

void set_winograd_convolutions(bool on) { g_winograd.store(on); }
void set_winograd_gradients(bool on) { g_winograd_gradients.store(on); }
bool winograd_gradients() { return g_winograd_gradients.load(); }
bool winograd_convolutions() { return g_winograd.load() && diffusers::detail::winograd_available(); }

}  // namespace dragd3d

namespace dragd3d::diffusers {

namespace {

// Below these many output pixels the direct convolution stays: the layout reorders (and, where the
// weights are not kept, their transform) eat what the Winograd arithmetic saves. Measured with
// diffusion_bench (BENCHMARKS.md, "Winograd weights kept"): with the weights kept, a bound of 64²
// against 128² made the VAE encoder at 512² 0.85× and at 256² 0.78× as long, the SD 2.1 UNet at
// 64×64 latents 0.90-0.97×; 32² was slower than 64² (the UNet's 1280-channel weights fill the
// cache). Transformed on every call, 64² had been slower than 128² (1.99-2.01 s against 1.92-1.95 s
// for the encoder at 512²).
constexpr int64_t kWinogradMinPixels = 64 * 64;          // weights kept (or room to keep them)
constexpr int64_t kWinogradUncachedMinPixels = 128 * 128;  // weights transformed on each call
// Nor with fewer input or output channels than this: oneDNN pads them to 16 and the reorders
// dominate. Measured with conv3x3_bench (BENCHMARKS.md, issue 40), Winograd over direct: the VAE's
// conv_in (3 → 128 channels at 512²) 3.3× without gradient and 1.3× with the input gradient, the
// tiny golden VAE's 8 → 8 at 256² 4.1× and 2.1×; 16 → 16 at 64²-128² 0.74-0.87×, 128 → 128 at 512²
// 0.46× and 0.33×.
constexpr int64_t kWinogradMinChannels = 16;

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

/// A buffer for `desc` from LibTorch's allocator, owned by `owner`.
memory scratch(const memory::desc& desc, at::Tensor& owner) {
  owner = at::empty({static_cast<int64_t>((desc.get_size() + 3) / 4)}, at::kFloat);
  return memory(desc, cpu_engine(), owner.data_ptr());
}

// The scratch memory of the Winograd calls (the input and output reordered to oneDNN's blocked
// layout, and its scratchpad of transformed tiles: about 5× the input at 512² for 128 channels).
// Each call leases one workspace, kept between calls and grown to the largest need, instead of
// allocating its buffers afresh: between the activations autograd keeps alive, fresh ones of a
// few hundred MiB each fragment the heap (the VAE encoder's forward + backward at 512² peaked at
// 7.3 GiB that way, against 4.3 with the direct convolutions). One workspace per concurrent call
// (two server jobs lease two); release_unused_winograd_weights() frees the idle ones.
std::mutex g_workspace_mutex;
std::vector<at::Tensor> g_idle_workspaces;

class WorkspaceLease {
 public:
  explicit WorkspaceLease(int64_t bytes) {
    {
      std::lock_guard lock(g_workspace_mutex);
      // The largest idle one (calls of one thread reuse theirs; a second job takes another).
      auto best = g_idle_workspaces.end();
      for (auto it = g_idle_workspaces.begin(); it != g_idle_workspaces.end(); ++it)
        if (best == g_idle_workspaces.end() || it->nbytes() > best->nbytes()) best = it;
      if (best != g_idle_workspaces.end()) {
        buffer_ = std::move(*best);
        g_idle_workspaces.erase(best);
      }
    }
    if (!buffer_.defined() || static_cast<int64_t>(buffer_.nbytes()) < bytes) {
      buffer_ = at::Tensor();  // freed before the larger one is allocated
      buffer_ = at::empty({(bytes + 3) / 4}, at::kFloat);
    }
  }
  ~WorkspaceLease() {
    std::lock_guard lock(g_workspace_mutex);
    g_idle_workspaces.push_back(std::move(buffer_));
  }
  WorkspaceLease(const WorkspaceLease&) = delete;
  WorkspaceLease& operator=(const WorkspaceLease&) = delete;

  /// A oneDNN memory for `desc` at the next free offset of the workspace.
  memory take(const memory::desc& desc) {
    void* at = static_cast<char*>(buffer_.data_ptr()) + used_;
    used_ += aligned(static_cast<int64_t>(desc.get_size()));
    TORCH_INTERNAL_ASSERT(used_ <= static_cast<int64_t>(buffer_.nbytes()), "winograd workspace overrun");
    return memory(desc, cpu_engine(), at);
  }
  static int64_t aligned(int64_t bytes) { return (bytes + 4095) / 4096 * 4096; }

 private:
  at::Tensor buffer_;
  int64_t used_ = 0;
};

// The weights of a convolution in its primitive's Winograd format (transformed tiles: 6×6 of F(4×4,
// 3×3), 4× the weights' size; oneDNN takes F(2×2, 3×3) with 4×4 for some small shapes), kept while
// the weight tensor lives unchanged. The models' weights are frozen
// (the VAE's in the prior), so every call would otherwise transform the same weights again.
struct CachedWeights {
  c10::weak_intrusive_ptr<c10::TensorImpl> owner;  // the weight (also of a transposed entry); does not
                                                   // keep it alive; while it is held, no other
                                                   // tensor gets this key's address
  const void* data = nullptr;                      // the weight's storage (set_data changes it)
  int64_t version = 0;                             // the weight's version (in-place changes bump it)
  memory::desc format;                             // the Winograd format (alike for all input sizes)
  at::Tensor buffer;
};

// At most this much is kept (detail::set_winograd_weight_cache_limit): the SD 2.1 UNet's
// convolutions at 64² and up take 253 MiB, the VAE encoder's at 512² 456 MiB, and as many again
// transposed where its input gradient is taken (the prior's deformed renders). Past it, the weights
// of further convolutions of ≥ 128² pixels are transformed on each call; smaller ones stay direct.
std::atomic<int64_t> g_weight_cache_limit{detail::kWinogradWeightCacheLimit};

// Keyed by the weight and whether the entry holds it transposed: the input gradient's convolution
// (WinogradConv3x3::backward) has the weights with O and C swapped and the kernel turned by 180°.
using WeightKey = std::pair<const c10::TensorImpl*, bool>;
std::mutex g_weights_mutex;
std::map<WeightKey, CachedWeights> g_weights;
int64_t g_weights_bytes = 0;

/// Drops the entries of weights that died (and `key`'s); the caller holds g_weights_mutex.
void drop_dead_weights(const WeightKey& key) {
  for (auto it = g_weights.begin(); it != g_weights.end();) {
    if (it->second.owner.expired() || it->first == key) {
      g_weights_bytes -= static_cast<int64_t>(it->second.buffer.nbytes());
      it = g_weights.erase(it);
    } else {
      ++it;
    }
  }
}

/// Whether `weight` (transposed: as the input gradient's convolution takes it) in p's format is
/// kept, or would be (room left once dead entries are dropped).
bool weights_kept_or_fit(const Primitive& p, const at::Tensor& weight, bool transposed) {
  std::lock_guard lock(g_weights_mutex);
  const WeightKey key{weight.unsafeGetTensorImpl(), transposed};
  int64_t live = 0;
  for (const auto& [k, c] : g_weights) {
    if (c.owner.expired()) continue;
    if (k == key && c.format == p.pd.weights_desc() && c.data == weight.data_ptr() && c.version == weight._version())
      return true;
    if (k != key) live += static_cast<int64_t>(c.buffer.nbytes());
  }
  return live + static_cast<int64_t>(p.pd.weights_desc().get_size()) <= g_weight_cache_limit.load();
}

/// The buffer of `weight` (transposed: [C, O, 3, 3] turned by 180°) in p's weights format: the
/// cached one, or transformed now (and cached).
at::Tensor weights_for(const Primitive& p, const at::Tensor& weight, bool transposed, dnnl::stream& stream) {
  const WeightKey key{weight.unsafeGetTensorImpl(), transposed};
  const auto version = weight._version();
  const auto fresh = [&](const CachedWeights& c) {
    return c.format == p.pd.weights_desc() && c.data == weight.data_ptr() && c.version == version && !c.owner.expired();
  };
  {
    std::lock_guard lock(g_weights_mutex);
    if (const auto it = g_weights.find(key); it != g_weights.end() && fresh(it->second))
      return it->second.buffer;
  }
  const auto wc = transposed ? weight.transpose(0, 1).flip({2, 3}).contiguous() : weight.contiguous();  // OIHW
  memory w_mem({{wc.size(0), wc.size(1), 3, 3}, memory::data_type::f32, memory::format_tag::oihw},
               cpu_engine(), wc.data_ptr());
  at::Tensor buffer;
  memory w = scratch(p.pd.weights_desc(), buffer);
  dnnl::reorder(w_mem, w).execute(stream, w_mem, w);
  stream.wait();
  std::lock_guard lock(g_weights_mutex);
  drop_dead_weights(key);  // and this weight's old entry (changed)
  if (g_weights_bytes + static_cast<int64_t>(buffer.nbytes()) <= g_weight_cache_limit.load()) {
    g_weights_bytes += buffer.nbytes();
    g_weights.emplace(key, CachedWeights{c10::weak_intrusive_ptr<c10::TensorImpl>(weight.getIntrusivePtr()),
                                         weight.data_ptr(), version, p.pd.weights_desc(), buffer});
  }
  return buffer;
}

/// The Winograd convolution of x with `weight` [O, C, 3, 3], or (transposed) with the weights of
/// the input gradient's convolution: [C, O, 3, 3], the kernel turned by 180° (x then has O channels).
at::Tensor winograd(const at::Tensor& x, const at::Tensor& weight, const at::Tensor& bias, bool transposed) {
  const int64_t in_channels = weight.size(transposed ? 0 : 1), out_channels = weight.size(transposed ? 1 : 0);
  TORCH_CHECK(x.dim() == 4 && x.device().is_cpu() && x.scalar_type() == at::kFloat, "winograd_conv3x3: x must be [B, C, H, W] float32 on the CPU");
  TORCH_CHECK(weight.dim() == 4 && in_channels == x.size(1) && weight.size(2) == 3 && weight.size(3) == 3 &&
                  weight.scalar_type() == at::kFloat && (!bias.defined() || bias.scalar_type() == at::kFloat),
              "winograd_conv3x3: weight must be [O, C, 3, 3] float32 with C = ", x.size(1), ", bias float32");
  // Seen by profilers and by diffusion_bench's FLOP counter (which counts the direct convolution's:
  // the weights as this convolution applies them, [out, in, 3, 3]).
  RECORD_FUNCTION("dragd3d::winograd_conv3x3",
                  std::vector<c10::IValue>({x, transposed ? weight.transpose(0, 1) : weight}));
  const int64_t B = x.size(0), C = in_channels, H = x.size(2), W = x.size(3), O = out_channels;
  const auto p = primitive_for(Shape{B, C, H, W, O, bias.defined()});
  if (!p) throw std::runtime_error("winograd_conv3x3: oneDNN has no Winograd kernel for this CPU and shape");
  const auto channels_last = x.is_contiguous(at::MemoryFormat::ChannelsLast) && !x.is_contiguous();
  const auto xc = channels_last ? x : x.contiguous();
  auto out = at::empty({B, O, H, W}, x.options().memory_format(channels_last ? at::MemoryFormat::ChannelsLast
                                                                             : at::MemoryFormat::Contiguous));
  at::internal::lazy_init_num_threads();  // oneDNN's OpenMP team follows this thread's LibTorch count
  dnnl::stream stream(cpu_engine());
  memory x_mem = user_memory(xc), out_mem = user_memory(out);
  const bool reorder_src = p->pd.src_desc() != x_mem.get_desc(), reorder_dst = p->pd.dst_desc() != out_mem.get_desc();
  const auto w_buf = weights_for(*p, weight, transposed, stream);
  const memory w(p->pd.weights_desc(), cpu_engine(), w_buf.data_ptr());
  WorkspaceLease workspace((reorder_src ? WorkspaceLease::aligned(static_cast<int64_t>(p->pd.src_desc().get_size())) : 0) +
                           (reorder_dst ? WorkspaceLease::aligned(static_cast<int64_t>(p->pd.dst_desc().get_size())) : 0) +
                           WorkspaceLease::aligned(static_cast<int64_t>(p->pd.scratchpad_desc().get_size())));
  memory src = reorder_src ? workspace.take(p->pd.src_desc()) : x_mem;
  memory dst = reorder_dst ? workspace.take(p->pd.dst_desc()) : out_mem;
  if (reorder_src) dnnl::reorder(x_mem, src).execute(stream, x_mem, src);
  std::unordered_map<int, memory> args{{DNNL_ARG_SRC, src}, {DNNL_ARG_WEIGHTS, w}, {DNNL_ARG_DST, dst}};
  at::Tensor bc;
  if (bias.defined()) {
    bc = bias.contiguous();
    args.emplace(DNNL_ARG_BIAS, memory({{O}, memory::data_type::f32, memory::format_tag::x}, cpu_engine(), bc.data_ptr()));
  }
  args.emplace(DNNL_ARG_SCRATCHPAD, workspace.take(p->pd.scratchpad_desc()));
  p->conv.execute(stream, args);
  if (reorder_dst) dnnl::reorder(dst, out_mem).execute(stream, dst, out_mem);
  stream.wait();
  return out;
}

/// Whether a 3×3 convolution of x [B, C, H, W] to O channels (weights kept or not) goes Winograd:
/// enough channels, a kernel for the shape, and its weights kept or the output large.
bool take_winograd(const at::Tensor& x, const at::Tensor& weight, const at::Tensor& bias, bool transposed) {
  const int64_t C = weight.size(transposed ? 0 : 1), O = weight.size(transposed ? 1 : 0);
  if (C < kWinogradMinChannels || O < kWinogradMinChannels) return false;
  const auto p = primitive_for(Shape{x.size(0), C, x.size(2), x.size(3), O, bias.defined()});
  return p && (x.size(2) * x.size(3) >= kWinogradUncachedMinPixels || weights_kept_or_fit(*p, weight, transposed));
}

/// The Winograd convolution under autograd, for frozen weights (the prior's VAE encoder): the
/// gradient goes to the input only, as the convolution of the output's gradient g with the
/// transposed weights, dL/dx = g ⋆ rot180(Wᵀ) (3×3, stride 1, padding 1: the forward's form),
/// itself on the Winograd path with its own kept weights. Nothing of x is saved.
struct FrozenWeights {  // not autograd inputs: the weights get no gradient
  at::Tensor weight, bias;
};

struct WinogradConv3x3 : torch::autograd::Function<WinogradConv3x3> {
  static at::Tensor forward(torch::autograd::AutogradContext* ctx, const at::Tensor& x, const FrozenWeights& w) {
    ctx->saved_data["weight"] = w.weight;
    return winograd(x, w.weight, w.bias, false);
  }
  static torch::autograd::variable_list backward(torch::autograd::AutogradContext* ctx,
                                                 torch::autograd::variable_list grads) {
    const auto weight = ctx->saved_data["weight"].toTensor();
    const auto& g = grads[0];
    at::Tensor dx;
    if (g.size(2) * g.size(3) >= kWinogradMinPixels && take_winograd(g, weight, {}, true))
      dx = winograd(g, weight, {}, true);
    else
      dx = at::conv2d(g, weight.transpose(0, 1).flip({2, 3}), {}, 1, 1);
    return {dx, at::Tensor()};
  }
};
#endif

}  // namespace

namespace detail {

void set_winograd_weight_cache_limit(int64_t bytes) {
#if DRAGD3D_HAVE_DNNL
  g_weight_cache_limit.store(bytes);
#else
  (void)bytes;
#endif
}

int64_t winograd_weight_cache_bytes() {
#if DRAGD3D_HAVE_DNNL
  std::lock_guard lock(g_weights_mutex);
  return g_weights_bytes;
#else
  return 0;
#endif
}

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
  return winograd(x, weight, bias, false);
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
  const bool grad_mode = at::GradMode::is_enabled();
  const bool frozen = !w.requires_grad() && !(b.defined() && b.requires_grad());
  const bool needs_grad = grad_mode && (x.requires_grad() || !frozen);
  const auto is = [](const torch::ExpandingArray<2>& a, int64_t v) { return (*a)[0] == v && (*a)[1] == v; };
  const auto* padding = c10::get_if<torch::ExpandingArray<2>>(&o.padding());
  if ((!needs_grad || (frozen && winograd_gradients())) && x.dim() == 4 && x.device().is_cpu() && x.scalar_type() == at::kFloat &&
      w.scalar_type() == at::kFloat && x.size(2) * x.size(3) >= kWinogradMinPixels && is(o.kernel_size(), 3) &&
      is(o.stride(), 1) && is(o.dilation(), 1) && padding && is(*padding, 1) && o.groups() == 1 &&
      c10::holds_alternative<torch::enumtype::kZeros>(o.padding_mode()) && winograd_convolutions()) {
#if DRAGD3D_HAVE_DNNL
    if (take_winograd(x, w, b, false))
      return needs_grad ? WinogradConv3x3::apply(x, FrozenWeights{w, b}) : winograd(x, w, b, false);
#endif
  }
  return layer.ptr()->forward(x);
}

}  // namespace dragd3d::diffusers

namespace dragd3d {

void release_unused_winograd_weights() {
#if DRAGD3D_HAVE_DNNL
  {
    std::lock_guard lock(diffusers::g_weights_mutex);
    diffusers::drop_dead_weights({nullptr, false});
  }
  std::lock_guard lock(diffusers::g_workspace_mutex);
  diffusers::g_idle_workspaces.clear();
#endif
}

}  // namespace dragd3d
