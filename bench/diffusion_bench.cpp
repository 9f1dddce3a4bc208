// Benchmarks of the SD 2.1-base UNet and VAE encoder with RANDOM weights (the public
// architecture; no real weights are needed): achieved GFLOP/s as a ratio to a large GEMM measured
// in the same run (the practical ceiling of this machine and LibTorch build), and peak memory.
//
//   diffusion_bench [--device=cpu|cuda] [--dtype=float32|bfloat16|float16] [--threads=N]
//                   [--attention=classic|sdpa|auto] [--channels-last=0|1] [--iters=N]
//                   [--attention-block=N] [--onednn-products=0|1] [--winograd=0|1]
//                   [--winograd-gradients=0|1] [--op-times=N]
//                   [--adaptive-ab=1] [benchmark flags]
//
// --attention-block=N: scores per block of the classic attention's blocked CPU inference path
// (default 2^22; 0 turns blocking off: one [B·H, L, S] score tensor per call, as before).
// --onednn-products=0: the Linear layers and the blocked attention's products as LibTorch's linear
// and mm (OpenBLAS sgemm) instead of the default oneDNN 1×1 convolutions (CPU float32 inference).
// --winograd=0: the 3×3 convolutions of ≥ 64² pixels as LibTorch's direct oneDNN convolution
// instead of the default Winograd F(4×4, 3×3) (CPU float32 inference, where oneDNN has it).
// --winograd-gradients=0: the encoder's forward + backward (frozen weights, gradient to the image)
// with LibTorch's direct convolution and its backward, as before issue 40; the default takes the
// Winograd path both ways.
// --adaptive-ab=1: the timed calls alternate (A B B A ...) between adaptive threads and the fixed
// count --threads in this one process, so that both see the same machine and heap; counters
// adaptive_s and fixed_s are their means, adaptive_over_fixed the ratio (issue 30's "costs ≤ 2 %").
// The wait policy is the process's for both (libgomp's spin unless GOMP_SPINCOUNT is set).
// --op-times=N: after the summary, the N operators with the largest self time of each case.
//
// Each case does one warm-up call, one FLOP-counting call, then --iters timed calls (default 2);
// the time reported is their mean (--iters=0 times the counting call itself). The ceiling is the
// faster of two 2048³ float32 GEMMs (8192³ on CUDA): torch::mm, and the same product as a 1×1
// convolution. A markdown table of all cases is printed last. Built without Google
// Benchmark (DRAGD3D_HAVE_GBENCH=0), it runs the same cases (--filter=TEXT) and prints the table.
//
// FLOPs are counted, not estimated: a RecordFunction observer sees every aten::convolution,
// convolution_backward, mm, addmm, bmm, baddbmm and fused-attention call of one (untimed) pass
// with its input shapes, and adds 2·M·N·K per GEMM-like product (multiply and add counted
// separately); the Winograd 3×3 convolutions count as the direct ones they replace. Elementwise
// ops, norms and softmax are not counted (they are the overhead the ratio
// to GEMM exposes).
#if !defined(DRAGD3D_HAVE_GBENCH)
#define DRAGD3D_HAVE_GBENCH __has_include(<benchmark/benchmark.h>)
#endif
#if DRAGD3D_HAVE_GBENCH
#include <benchmark/benchmark.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>
#endif
#include <torch/torch.h>
#include <ATen/record_function.h>
#include <torch/cuda.h>
#include <torch/version.h>

#include <sys/resource.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <functional>
#include <limits>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "dragd3d/core/threads.h"
#include "dragd3d/diffusion/attention_backend.h"
#include "dragd3d/diffusion/autoencoder_kl.h"
#include "dragd3d/diffusion/conv2d.h"
#include "dragd3d/diffusion/guidance.h"
#include "dragd3d/diffusion/noise_schedule.h"
#include "dragd3d/diffusion/unet_2d_condition.h"

#if defined(DRAGD3D_BENCH_CUDA)
#include <c10/cuda/CUDACachingAllocator.h>
#endif

namespace {

using dragd3d::AttentionBackend;

struct Settings {
  c10::Device device = c10::kCPU;
  c10::ScalarType dtype = torch::kFloat32;
  int threads = 2;
  AttentionBackend attention = AttentionBackend::kAuto;
  bool channels_last = false;
  int iters = 2;
  int op_times = 0;  ///< print the N operators with the largest self time per case
  bool adaptive_ab = false;  ///< --adaptive-ab=1: timed calls alternate adaptive / fixed threads
};
Settings g;
double g_gemm_gflops = 0;  ///< the ceiling, from the GEMM benchmark of this run

// ---- FLOP counter ------------------------------------------------------------------------------

std::atomic<int64_t> g_flops{0};
std::mutex g_flops_mutex;
std::map<std::string, int64_t> g_flops_by_op;  ///< of the counting call, for --op-times

std::vector<int64_t> sizes_of(const c10::IValue& v) {
  if (!v.isTensor()) return {};
  const auto s = v.toTensor().sizes();
  return {s.begin(), s.end()};
}

int64_t conv_flops(const std::vector<int64_t>& out, const std::vector<int64_t>& w, int64_t groups) {
  // 2 · N · Cout · Hout · Wout · (Cin/groups) · kh · kw; w = [Cout, Cin/groups, kh, kw]
  (void)groups;
  if (out.size() != 4 || w.size() != 4) return 0;
  return 2 * out[0] * out[1] * out[2] * out[3] * w[1] * w[2] * w[3];
}

std::vector<int64_t> conv_out_shape(const std::vector<int64_t>& in, const std::vector<int64_t>& w,
                                    const std::vector<int64_t>& stride, const std::vector<int64_t>& pad,
                                    const std::vector<int64_t>& dil) {
  if (in.size() != 4 || w.size() != 4) return {};
  // A one-element list applies to both dimensions (the functional API's `stride=1`).
  auto nth = [](const std::vector<int64_t>& v, int d) { return v.size() == 1 ? v[0] : v.at(d); };
  std::vector<int64_t> out{in[0], w[0], 0, 0};
  for (int d = 0; d < 2; ++d)
    out[2 + d] = (in[2 + d] + 2 * nth(pad, d) - nth(dil, d) * (w[2 + d] - 1) - 1) / nth(stride, d) + 1;
  return out;
}

std::unique_ptr<at::ObserverContext> count_op(const at::RecordFunction& fn) {
  const char* name = fn.name();
  const auto in = fn.inputs();
  auto is = [&](const char* n) { return std::strcmp(name, n) == 0; };
  int64_t f = 0;
  if (is("aten::convolution") && in.size() >= 9) {
    auto out = conv_out_shape(sizes_of(in[0]), sizes_of(in[1]), in[3].toIntVector(), in[4].toIntVector(),
                              in[5].toIntVector());
    f = conv_flops(out, sizes_of(in[1]), in[8].toInt());
  } else if (is("dragd3d::winograd_conv3x3") && in.size() >= 2) {
    // Counted as the direct convolution it replaces (3×3, stride 1, padding 1: output = input size),
    // so its GFLOP/s is the direct-equivalent rate and the rows stay comparable.
    auto x = sizes_of(in[0]), w = sizes_of(in[1]);
    if (x.size() == 4 && w.size() == 4) f = conv_flops({x[0], w[0], x[2], x[3]}, w, 1);
  } else if (is("aten::convolution_backward") && in.size() >= 11) {
    const auto mask = in[10].toBoolList();
    const int64_t base = conv_flops(sizes_of(in[0]), sizes_of(in[2]), in[9].toInt());
    f = base * ((mask.get(0) ? 1 : 0) + (mask.get(1) ? 1 : 0));
  } else if (is("aten::mm") && in.size() >= 2) {
    auto a = sizes_of(in[0]), b = sizes_of(in[1]);
    if (a.size() == 2 && b.size() == 2) f = 2 * a[0] * a[1] * b[1];
  } else if (is("aten::addmm") && in.size() >= 3) {
    auto a = sizes_of(in[1]), b = sizes_of(in[2]);
    if (a.size() == 2 && b.size() == 2) f = 2 * a[0] * a[1] * b[1];
  } else if (is("aten::bmm") && in.size() >= 2) {
    auto a = sizes_of(in[0]), b = sizes_of(in[1]);
    if (a.size() == 3 && b.size() == 3) f = 2 * a[0] * a[1] * a[2] * b[2];
  } else if (is("aten::baddbmm") && in.size() >= 3) {
    auto a = sizes_of(in[1]), b = sizes_of(in[2]);
    if (a.size() == 3 && b.size() == 3) f = 2 * a[0] * a[1] * a[2] * b[2];
  } else if (std::strncmp(name, "aten::_scaled_dot_product_", 26) == 0 &&
             (std::strstr(name, "flash") || std::strstr(name, "efficient") || std::strstr(name, "cudnn")) &&
             in.size() >= 3) {
    // Fused kernels (LibTorch 2.x): q [B, H, L, D], k [B, H, S, D]; QKᵀ and PV.
    // Their backward is counted as twice the forward (dQ, dK, dV, dP), recomputation not counted.
    auto q = sizes_of(in[std::strstr(name, "backward") ? 1 : 0]), k = sizes_of(in[std::strstr(name, "backward") ? 2 : 1]);
    if (q.size() == 4 && k.size() == 4) {
      f = 4 * q[0] * q[1] * q[2] * k[2] * q[3];
      if (std::strstr(name, "backward")) f *= 2;
    }
  }
  if (f) {
    g_flops += f;
    std::lock_guard<std::mutex> lock(g_flops_mutex);
    g_flops_by_op[name] += f;
  }
  return nullptr;
}

/// FLOPs of one call of `fn`.
int64_t count_flops(const std::function<void()>& fn) {
  g_flops = 0;
  g_flops_by_op.clear();
  auto handle = at::addGlobalCallback(
      at::RecordFunctionCallback(count_op).needsInputs(true).scopes({at::RecordScope::FUNCTION}));
  fn();
  at::removeCallback(handle);
  return g_flops.load();
}

// ---- time per operator (--op-times=N) ----------------------------------------------------------
// The self time of every aten operator of the timed calls (its time less that of the operators it
// calls), summed by name, then the N largest printed after the summary table. Operators run on the
// calling thread; their intra-op workers are inside the caller's time.

struct OpFrame {
  const char* name;
  std::chrono::steady_clock::time_point start;
  double children = 0;
};
thread_local std::vector<OpFrame> t_op_stack;
std::mutex g_op_mutex;
std::map<std::string, std::pair<double, int64_t>> g_op_self;  ///< name → (self seconds, calls)

std::unique_ptr<at::ObserverContext> op_enter(const at::RecordFunction& fn) {
  t_op_stack.push_back({fn.name(), std::chrono::steady_clock::now()});
  return nullptr;
}

void op_exit(const at::RecordFunction&, at::ObserverContext*) {
  if (t_op_stack.empty()) return;
  const auto f = t_op_stack.back();
  t_op_stack.pop_back();
  const double total = std::chrono::duration<double>(std::chrono::steady_clock::now() - f.start).count();
  if (!t_op_stack.empty()) t_op_stack.back().children += total;
  std::lock_guard<std::mutex> lock(g_op_mutex);
  auto& e = g_op_self[f.name];
  e.first += total - f.children;
  e.second += 1;
}

// ---- timing and memory -------------------------------------------------------------------------

void sync() {
  if (g.device.is_cuda()) torch::cuda::synchronize();
}

double peak_rss_gib() {
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  return static_cast<double>(ru.ru_maxrss) / (1024.0 * 1024.0);  // ru_maxrss is in KiB on Linux
}

void reset_device_peak() {
#if defined(DRAGD3D_BENCH_CUDA)
  if (g.device.is_cuda()) c10::cuda::CUDACachingAllocator::resetPeakStats(g.device.index() < 0 ? 0 : g.device.index());
#endif
}

double device_peak_gib() {
#if defined(DRAGD3D_BENCH_CUDA)
  if (g.device.is_cuda()) {
    const auto stats = c10::cuda::CUDACachingAllocator::getDeviceStats(g.device.index() < 0 ? 0 : g.device.index());
    // allocated_bytes[0] is StatType::AGGREGATE (an enum whose namespace moved between versions).
    return static_cast<double>(stats.allocated_bytes[0].peak) / (1024.0 * 1024.0 * 1024.0);
  }
#endif
  return 0;
}

struct Result {
  std::string name;
  double gflop = 0, seconds = 0, gflops = 0, of_gemm = 0, peak_rss = 0, peak_dev = 0, params_m = 0;
  double winograd_weights_mib = 0;  ///< the Winograd path's transformed weights after the case (conv2d.h)
  double adaptive_s = 0, fixed_s = 0;  ///< --adaptive-ab: mean seconds of the calls of each kind
  int threads_min = 0, threads_max = 0;  ///< the intra-op thread counts of the timed calls (adaptive threads)
  struct Op {
    std::string name;
    double seconds = 0;  ///< self time per call of the case
    double calls = 0;    ///< per call of the case
    double gflop = 0;    ///< counted FLOPs per call of the case (GEMM-like operators only)
  };
  std::vector<Op> ops;  ///< largest self times first (--op-times)
};
std::vector<Result> g_results;

/// A warm-up call of `fn`, a FLOP-counting call, then `g.iters` timed calls: GFLOP/s, the ratio to the
/// GEMM ceiling, seconds per call and peak memory.
Result measure(const std::string& name, const std::function<void()>& fn) {
  reset_device_peak();
  Result r;
  r.name = name;
  double total = 0;
  // An uncounted, untimed first call: one-time work (oneDNN primitives, first-touch pages of the
  // heap) would otherwise be timed.
  dragd3d::adapt_threads();  // as the edit and txt2img loops, once per call (untimed)
  fn();
  sync();
  const auto t0 = std::chrono::steady_clock::now();
  r.gflop = static_cast<double>(count_flops([&] { fn(); sync(); })) / 1e9;
  if (g.iters == 0) {
    // --iters=0: the counting call is the one timed (for slow CPU cases; the observer's cost is
    // per op, negligible next to multi-second convolutions).
    total = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  }
  std::optional<at::CallbackHandle> op_handle;
  if (g.op_times > 0 && g.iters > 0) {
    g_op_self.clear();
    op_handle = at::addGlobalCallback(at::RecordFunctionCallback(op_enter, op_exit).scopes({at::RecordScope::FUNCTION}));
  }
  r.threads_min = r.threads_max = torch::get_num_threads();  // the counting call's (--iters=0)
  int adaptive_calls = 0, fixed_calls = 0;
  for (int i = 0; i < g.iters; ++i) {
    // --adaptive-ab: A B B A A B ... (i = 0, 3, 4, 7, 8, ... adaptive). The others run at --threads
    // without asking the governor, which keeps measuring (it takes a count set by someone else as
    // its new ceiling, which is --threads again).
    const bool adaptive = !g.adaptive_ab || (i % 4 == 0 || i % 4 == 3);
    if (adaptive)
      dragd3d::adapt_threads();
    else if (torch::get_num_threads() != g.threads)
      torch::set_num_threads(g.threads);  // only when it changed: setting the count costs a GEMM's time
    const int threads = torch::get_num_threads();
    if (i == 0) r.threads_min = r.threads_max = threads;
    r.threads_min = std::min(r.threads_min, threads);
    r.threads_max = std::max(r.threads_max, threads);
    const auto t0 = std::chrono::steady_clock::now();
    fn();
    sync();
    const double dt = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    total += dt;
    (adaptive ? r.adaptive_s : r.fixed_s) += dt;
    ++(adaptive ? adaptive_calls : fixed_calls);
  }
  r.adaptive_s /= std::max(adaptive_calls, 1);
  r.fixed_s /= std::max(fixed_calls, 1);
  if (op_handle) {
    at::removeCallback(*op_handle);
    // The profiled operators run inside the convolution/linear wrappers the counter sees: credit
    // each counted name's FLOPs to the operator that does the work.
    auto flops_of = [](const std::string& op) -> double {
      const auto take = [](const char* n) { const auto it = g_flops_by_op.find(n); return it == g_flops_by_op.end() ? 0 : it->second; };
      if (op == "aten::mkldnn_convolution" || op == "aten::cudnn_convolution")
        return static_cast<double>(take("aten::convolution"));
      if (op == "aten::mkldnn_convolution_backward" || op == "aten::cudnn_convolution_backward_input")
        return static_cast<double>(take("aten::convolution_backward"));
      return static_cast<double>(take(op.c_str()));
    };
    for (const auto& [op, v] : g_op_self)
      r.ops.push_back({op, v.first / g.iters, static_cast<double>(v.second) / g.iters, flops_of(op) / 1e9});
    std::sort(r.ops.begin(), r.ops.end(), [](const auto& a, const auto& b) { return a.seconds > b.seconds; });
    if (r.ops.size() > static_cast<size_t>(g.op_times)) r.ops.resize(g.op_times);
  }
  r.seconds = total / std::max(g.iters, 1);
  r.gflops = r.gflop / r.seconds;
  r.of_gemm = g_gemm_gflops > 0 ? r.gflops / g_gemm_gflops : 0;
  r.peak_rss = peak_rss_gib();
  r.peak_dev = device_peak_gib();
  r.winograd_weights_mib = static_cast<double>(dragd3d::diffusers::detail::winograd_weight_cache_bytes()) / (1 << 20);
  return r;
}

torch::TensorOptions opts() { return torch::TensorOptions().device(g.device).dtype(g.dtype); }

at::Tensor layout(at::Tensor t) { return g.channels_last ? t.contiguous(at::MemoryFormat::ChannelsLast) : t; }

// ---- benchmarks --------------------------------------------------------------------------------

// The ceiling: an n³ GEMM through torch::mm (the BLAS), and the same product as a 1×1 convolution
// (oneDNN on the CPU, cuDNN on CUDA; channels-last when --channels-last=1), whichever is faster.
Result bench_gemm(const std::string& name, int64_t n, bool as_convolution) {
  at::Tensor a, b, c;
  if (as_convolution) {
    a = layout(torch::randn({1, n, n / 64, 64}, opts()));  // K = n channels, N = n pixels
    b = layout(torch::randn({n, n, 1, 1}, opts()));         // M = n output channels
  } else {
    a = torch::randn({n, n}, opts()), b = torch::randn({n, n}, opts());
  }
  torch::NoGradGuard no_grad;
  // The ceiling is cheap to measure: three rounds of at least 5 timed calls whatever --iters says,
  // and the fastest round counts (on a shared VM single rounds varied by up to 2×).
  const int iters = g.iters;
  g.iters = std::max(iters, 5);
  Result r;
  for (int round = 0; round < 3; ++round) {
    auto m = measure(name, [&] { c = as_convolution ? torch::conv2d(a, b) : torch::mm(a, b); });
    if (round == 0 || m.seconds < r.seconds) r = m;
  }
  g.iters = iters;
  // The ceiling for the ratios of the benchmarks that follow.
  g_gemm_gflops = std::max(g_gemm_gflops, r.gflops);
  r.of_gemm = r.gflops / g_gemm_gflops;
  return r;
}

dragd3d::UNet2DConditionModel& unet() {
  static auto m = [] {
    auto u = dragd3d::UNet2DConditionModel::from_config(dragd3d::UNet2DConditionConfig::sd21_base(), 0);
    u.to(g.device, g.dtype);
    u.set_requires_grad(false);
    u.set_attention_backend(g.attention);
    u.set_channels_last(g.channels_last);
    return u;
  }();
  return m;
}

dragd3d::AutoencoderKL& vae() {
  static auto m = [] {
    auto v = dragd3d::AutoencoderKL::from_config(dragd3d::AutoencoderKLConfig::sd_vae(), 0);
    v.to(g.device, g.dtype);
    v.set_requires_grad(false);  // the prior's VAE is frozen; gradients flow to the image only
    v.set_attention_backend(g.attention);
    v.set_channels_last(g.channels_last);
    return v;
  }();
  return m;
}

Result bench_unet(const std::string& name, int64_t batch, int64_t size) {
  auto& u = unet();
  auto x = layout(torch::randn({batch, 4, size, size}, opts()));
  auto ehs = torch::randn({batch, 77, 1024}, opts());
  auto t = torch::full({batch}, 500, torch::TensorOptions().dtype(torch::kInt64).device(g.device));
  torch::NoGradGuard no_grad;
  at::Tensor y;
  auto r = measure(name, [&] { y = u.forward(x, t, ehs); });
  r.params_m = static_cast<double>(u.num_parameters()) / 1e6;
  return r;
}

Result bench_vae_encoder(const std::string& name, int64_t size, bool backward) {
  auto& v = vae();
  auto x = layout(torch::rand({1, 3, size, size}, opts()) * 2 - 1);
  auto eps = torch::randn({1, 4, size / 8, size / 8}, opts());
  auto g_lat = torch::randn({1, 4, size / 8, size / 8}, opts());
  Result r;
  if (backward) {
    // The prior's pass: z = scaling·sample(x); inject the gradient g as d/dz; d/dx by backprop.
    r = measure(name, [&] {
      auto xi = x.detach().requires_grad_(true);
      auto z = v.encode(xi).sample(eps) * v.scaling_factor();
      z.backward(g_lat);
    });
  } else {
    torch::NoGradGuard no_grad;
    r = measure(name, [&] { auto z = v.encode(x).sample(eps); });
  }
  r.params_m = static_cast<double>(v.num_parameters()) / 1e6;
  return r;
}

// Stage means of the last prior-step case (timed calls only), printed after the summary table.
std::vector<std::pair<std::string, double>> g_stage_ms;
std::string g_stage_case;

// The network half of one DragD3D iteration with the diffusion prior (DESIGN §1.4): `views`
// renders of size² (random images stand in for the deformed and the reference renders) through
// the VAE encoder — with autograd for the deformed ones, without for the reference — one UNet call
// on every sample (views × 2 sides × (1 + 3) Perp-Neg conditionings, no negative skipped: 32
// samples for 4 views, the largest batch an iteration can need), DDS guidance, and the backward of
// the injected gradient through the encoder to the images. The renderer, the Poisson solve and
// Adan run on the CPU in dragd3d (prior_bench and deform_bench time them).
Result bench_prior_step(const std::string& name, int64_t views, int64_t size) {
  auto& v = vae();
  auto& u = unet();
  const dragd3d::NoiseSchedule schedule(dragd3d::SchedulerConfig::stable_diffusion());
  constexpr int64_t K = 3;
  auto x = layout(torch::rand({views, 3, size, size}, opts()) * 2 - 1);
  auto x_ref = layout(torch::rand({views, 3, size, size}, opts()) * 2 - 1);
  const auto f32 = torch::TensorOptions().device(g.device).dtype(torch::kFloat32);
  auto eps = torch::randn({views, 4, size / 8, size / 8}, opts());
  auto noise = torch::randn({views, 4, size / 8, size / 8}, f32);
  auto emb = torch::randn({(1 + K) * views, 77, 1024}, opts());
  auto weights = torch::full({K * views}, -1.0f);
  weights.slice(0, 0, views).fill_(1.0f);
  auto t = torch::randint(20, 981, {views}, torch::TensorOptions().dtype(torch::kInt64));
  double vae_fwd = 0, unet_ms = 0, vae_bwd = 0;
  int calls = 0;
  int64_t batch = 0;
  using Clock = std::chrono::steady_clock;
  auto ms = [](Clock::time_point a, Clock::time_point b) { return std::chrono::duration<double, std::milli>(b - a).count(); };
  auto r = measure(name, [&] {
    const auto t0 = Clock::now();
    auto xi = x.detach().requires_grad_(true);
    auto z = v.encode(xi).sample(eps) * v.scaling_factor();
    at::Tensor z_ref;
    {
      torch::NoGradGuard no_grad;
      z_ref = v.encode(x_ref).sample(eps) * v.scaling_factor();
    }
    sync();
    const auto t1 = Clock::now();
    const dragd3d::GuidanceInputs in{z.detach(), z_ref, noise, t, emb, weights};
    const auto res = dragd3d::score_distillation(u, schedule, in, dragd3d::GuidanceOptions{});
    sync();
    const auto t2 = Clock::now();
    dragd3d::inject_gradient(z, res.grad).backward();
    sync();
    const auto t3 = Clock::now();
    batch = res.unet_batch;
    // The warm-up and the counting call are not stage times (with --iters=0 the counting call is).
    if (calls++ < (g.iters > 0 ? 2 : 1)) return;
    vae_fwd += ms(t0, t1), unet_ms += ms(t1, t2), vae_bwd += ms(t2, t3);
  });
  const double n = std::max(1, g.iters);
  g_stage_case = name + " (UNet batch " + std::to_string(batch) + ")";
  g_stage_ms = {{"VAE encoder forward (deformed + reference)", vae_fwd / n},
                {"UNet (one batch) + DDS guidance", unet_ms / n},
                {"VAE encoder backward (injected gradient)", vae_bwd / n},
                {"total", (vae_fwd + unet_ms + vae_bwd) / n}};
  return r;
}

bool take_flag(const char* arg, const char* name, std::string& value) {
  const size_t n = std::strlen(name);
  if (std::strncmp(arg, name, n) == 0 && arg[n] == '=') {
    value = arg + n + 1;
    return true;
  }
  return false;
}

}  // namespace

// The OpenMP wait policy of the CLI (core/threads.h): a bounded spin at a fixed thread count.
DRAGD3D_OPENMP_BOUNDED_SPIN();

int main(int argc, char** argv) {
  dragd3d::configure_allocator();  // as the CLI (app/main.cpp): large blocks are reused, not re-faulted
  std::vector<char*> rest{argv[0]};
  for (int i = 1; i < argc; ++i) {
    std::string v;
    if (take_flag(argv[i], "--device", v)) {
      g.device = c10::Device(v);
    } else if (take_flag(argv[i], "--dtype", v)) {
      g.dtype = v == "bfloat16" ? torch::kBFloat16 : v == "float16" ? torch::kFloat16 : torch::kFloat32;
      if (v != "bfloat16" && v != "float16" && v != "float32") {
        std::fprintf(stderr, "diffusion_bench: --dtype must be float32, bfloat16 or float16\n");
        return 2;
      }
    } else if (take_flag(argv[i], "--threads", v)) {
      g.threads = std::stoi(v);
    } else if (take_flag(argv[i], "--attention", v)) {
      g.attention = dragd3d::parse_attention_backend(v.c_str());
    } else if (take_flag(argv[i], "--channels-last", v)) {
      g.channels_last = v == "1";
    } else if (take_flag(argv[i], "--iters", v)) {
      g.iters = std::stoi(v);
    } else if (take_flag(argv[i], "--attention-block", v)) {
      char* end = nullptr;
      const long long n = std::strtoll(v.c_str(), &end, 10);
      if (v.empty() || *end != '\0') {
        std::fprintf(stderr, "diffusion_bench: --attention-block=%s: expected an integer (0 turns blocking off)\n", v.c_str());
        return 2;
      }
      dragd3d::set_attention_block_scores(n > 0 ? n : std::numeric_limits<int64_t>::max());
    } else if (take_flag(argv[i], "--onednn-products", v)) {
      if (v != "0" && v != "1") {
        std::fprintf(stderr, "diffusion_bench: --onednn-products must be 0 or 1\n");
        return 2;
      }
      dragd3d::set_onednn_products(v == "1");
    } else if (take_flag(argv[i], "--winograd-gradients", v)) {
      if (v != "0" && v != "1") {
        std::fprintf(stderr, "diffusion_bench: --winograd-gradients must be 0 or 1\n");
        return 2;
      }
      dragd3d::set_winograd_gradients(v == "1");
    } else if (take_flag(argv[i], "--winograd", v)) {
      if (v != "0" && v != "1") {
        std::fprintf(stderr, "diffusion_bench: --winograd must be 0 or 1\n");
        return 2;
      }
      dragd3d::set_winograd_convolutions(v == "1");
    } else if (take_flag(argv[i], "--adaptive-ab", v)) {
      if (v != "0" && v != "1") {
        std::fprintf(stderr, "diffusion_bench: --adaptive-ab must be 0 or 1\n");
        return 2;
      }
      g.adaptive_ab = v == "1";
    } else if (take_flag(argv[i], "--op-times", v)) {
      g.op_times = std::stoi(v);
    } else {
      rest.push_back(argv[i]);
    }
  }
  if (g.device.is_cuda() && !torch::cuda::is_available()) {
    std::fprintf(stderr, "diffusion_bench: --device=%s but CUDA is not available\n", g.device.str().c_str());
    return 2;
  }
  torch::set_num_threads(g.threads);
  // Adaptive threads up to --threads, as the CLI (DRAGD3D_ADAPTIVE_THREADS=0 keeps the count).
  spdlog::set_default_logger(spdlog::stderr_color_mt("dragd3d"));  // stdout holds the results
  const bool adaptive = dragd3d::enable_adaptive_threads([] { return torch::get_num_threads(); },
                                                          [](int n) { torch::set_num_threads(n); });
  if (g.adaptive_ab && !adaptive) {
    std::fprintf(stderr, "diffusion_bench: --adaptive-ab=1 needs adaptive threads (DRAGD3D_ADAPTIVE_THREADS "
                         "and DRAGD3D_THREADS unset, --threads of 2 or more)\n");
    return 2;
  }
  if (g.device.is_cuda()) {
    // TF32 off: the GEMM ceiling and the models then use the same arithmetic.
    at::globalContext().setAllowTF32CuBLAS(false);
    at::globalContext().setAllowTF32CuDNN(false);
    at::globalContext().setBenchmarkCuDNN(true);
  }
  const std::string tag = std::string(c10::toString(g.dtype)) + (g.channels_last ? "/channels_last" : "");
  std::vector<std::pair<std::string, std::function<Result(const std::string&)>>> cases;
  const int64_t gemm_n = g.device.is_cuda() ? 8192 : 2048;
  cases.emplace_back("GEMM/" + std::to_string(gemm_n), [=](const std::string& n) { return bench_gemm(n, gemm_n, false); });
  cases.emplace_back("GEMM_as_1x1_convolution/" + std::to_string(gemm_n),
                     [=](const std::string& n) { return bench_gemm(n, gemm_n, true); });
  for (int64_t b : {1, 2})
    cases.emplace_back("UNet_forward/64x64/batch:" + std::to_string(b),
                       [=](const std::string& n) { return bench_unet(n, b, 64); });
  for (int64_t size : {256, 512})
    for (bool bwd : {false, true})
      cases.emplace_back(std::string(bwd ? "VAE_encoder_forward_backward/" : "VAE_encoder_forward/") +
                             std::to_string(size),
                         [=](const std::string& n) { return bench_vae_encoder(n, size, bwd); });
  // One iteration's network work: 4 views at 512² on a GPU; a small smoke case otherwise.
  for (const auto& [views, size] : g.device.is_cuda() ? std::vector<std::pair<int64_t, int64_t>>{{4, 512}}
                                                      : std::vector<std::pair<int64_t, int64_t>>{{1, 64}})
    cases.emplace_back("Prior_step/" + std::to_string(views) + "x" + std::to_string(size),
                       [=](const std::string& n) { return bench_prior_step(n, views, size); });

#if DRAGD3D_HAVE_GBENCH
  for (const auto& [name, fn] : cases) {
    const std::string full = name + "/" + tag;
    benchmark::RegisterBenchmark(full.c_str(), [full, fn = fn](benchmark::State& state) {
      Result r;
      for (auto _ : state) {
        r = fn(full);
        state.SetIterationTime(r.seconds);  // the mean of --iters timed calls
      }
      state.counters["GFLOP"] = r.gflop;
      state.counters["GFLOP/s"] = r.gflops;
      state.counters["of_GEMM"] = r.of_gemm;
      state.counters["peak_rss_GiB"] = r.peak_rss;
      state.counters["threads_min"] = r.threads_min;  // below --threads: the adaptive count cut it
      state.counters["threads_max"] = r.threads_max;
      state.counters["winograd_weights_MiB"] = r.winograd_weights_mib;
      if (g.adaptive_ab) {
        state.counters["adaptive_s"] = r.adaptive_s;
        state.counters["fixed_s"] = r.fixed_s;
        state.counters["adaptive_over_fixed"] = r.fixed_s > 0 ? r.adaptive_s / r.fixed_s : 0;
      }
      if (g.device.is_cuda()) state.counters["peak_dev_GiB"] = r.peak_dev;
      if (r.params_m > 0) state.counters["params_M"] = r.params_m;
      g_results.push_back(r);
    })->Iterations(1)->UseManualTime()->Unit(benchmark::kMillisecond);
  }
  int rest_argc = static_cast<int>(rest.size());
  benchmark::AddCustomContext("torch", TORCH_VERSION);
  benchmark::AddCustomContext("device", g.device.str());
  benchmark::AddCustomContext("intra_op_threads", std::to_string(at::get_num_threads()));
  benchmark::AddCustomContext("mkldnn", at::hasMKLDNN() ? "yes" : "no");
  benchmark::AddCustomContext("winograd", dragd3d::winograd_convolutions() ? "yes" : "no");
  benchmark::AddCustomContext("winograd_gradients", dragd3d::winograd_gradients() ? "yes" : "no");
  benchmark::Initialize(&rest_argc, rest.data());
  if (benchmark::ReportUnrecognizedArguments(rest_argc, rest.data())) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
#else
  // Without Google Benchmark (e.g. a GPU image without it): the same cases, optionally filtered
  // by a substring given as --filter=TEXT.
  std::string filter;
  for (size_t i = 1; i < rest.size(); ++i)
    if (!take_flag(rest[i], "--filter", filter)) {
      std::fprintf(stderr, "diffusion_bench: unknown argument '%s'\n", rest[i]);
      return 2;
    }
  for (const auto& [name, fn] : cases) {
    const std::string full = name + "/" + tag;
    if (!filter.empty() && full.find(filter) == std::string::npos && name.rfind("GEMM", 0) != 0) continue;
    g_results.push_back(fn(full));
    std::printf("done: %s\n", full.c_str());
    std::fflush(stdout);
  }
#endif
  // The summary table, last.
  std::printf("\n| benchmark (torch %s, %s, %d threads) | ms/call | GFLOP | GFLOP/s | of GEMM | peak RSS GiB%s |\n",
              TORCH_VERSION, g.device.str().c_str(), at::get_num_threads(), g.device.is_cuda() ? " | peak GPU GiB" : "");
  std::printf("|---|---:|---:|---:|---:|---:%s|\n", g.device.is_cuda() ? "|---:" : "");
  for (auto& r : g_results) {
    if (r.name.rfind("GEMM", 0) == 0) r.of_gemm = r.gflops / g_gemm_gflops;  // against the faster GEMM
    std::printf("| %s | %.1f | %.1f | %.1f | %.2f | %.2f", r.name.c_str(), r.seconds * 1e3, r.gflop, r.gflops, r.of_gemm,
                r.peak_rss);
    if (g.device.is_cuda()) std::printf(" | %.2f", r.peak_dev);
    std::printf(" |\n");
  }
  for (const auto& r : g_results) {
    if (r.ops.empty()) continue;
    std::printf("\n| operator of %s (self time) | ms/call | share | calls/call | GFLOP/s |\n|---|---:|---:|---:|---:|\n",
                r.name.c_str());
    for (const auto& op : r.ops) {
      std::printf("| %s | %.1f | %.1f%% | %.0f |", op.name.c_str(), op.seconds * 1e3, 100 * op.seconds / r.seconds, op.calls);
      if (op.gflop > 0) std::printf(" %.1f |\n", op.gflop / op.seconds); else std::printf(" |\n");
    }
  }
  if (!g_stage_ms.empty()) {
    std::printf("\n| stage of %s | ms |\n|---|---:|\n", g_stage_case.c_str());
    for (const auto& [stage, v] : g_stage_ms) std::printf("| %s | %.1f |\n", stage.c_str(), v);
  }
  return 0;
}
