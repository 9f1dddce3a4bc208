// Text-encoder benchmark: the SD 2.1-base CLIP text encoder (23 layers × 1024, 16 heads, gelu,
// ffn 4096, vocab 49408) with RANDOM weights, 77 tokens, float32, at 2 LibTorch threads. Each
// figure is reported as achieved GFLOP/s and as a ratio to a large float32 GEMM measured in the
// same process (the practical CPU ceiling), with the peak resident memory.
#include <ATen/Parallel.h>
#include <benchmark/benchmark.h>
#include <sys/resource.h>
#include <torch/torch.h>

#include <chrono>

#include "dragd3d/diffusion/clip_text_model.h"

namespace {

constexpr int kThreads = 2;

double peak_rss_mb() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_maxrss) / 1024.0;
}

/// GFLOP/s of a 2048³ float32 matmul (best of 5), the ceiling the ratios refer to.
double gemm_gflops() {
  static const double value = [] {
    at::set_num_threads(kThreads);
    torch::NoGradGuard ng;
    const int64_t n = 2048;
    auto a = torch::randn({n, n}), b = torch::randn({n, n});
    auto c = torch::matmul(a, b);  // warm-up
    double best = 0;
    for (int i = 0; i < 5; ++i) {
      const auto t0 = std::chrono::steady_clock::now();
      c = torch::matmul(a, b);
      const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      best = std::max(best, 2.0 * n * n * n / s / 1e9);
    }
    benchmark::DoNotOptimize(c.data_ptr());
    return best;
  }();
  return value;
}

void BM_GemmFloat32_2048(benchmark::State& state) {
  at::set_num_threads(kThreads);
  torch::NoGradGuard ng;
  const int64_t n = 2048;
  auto a = torch::randn({n, n}), b = torch::randn({n, n});
  for (auto _ : state) {
    auto c = torch::matmul(a, b);
    benchmark::DoNotOptimize(c.data_ptr());
  }
  state.counters["GFLOPs"] = benchmark::Counter(2.0 * n * n * n / 1e9, benchmark::Counter::kIsIterationInvariantRate);
}

void BM_CLIPTextEncoderSd21Base(benchmark::State& state) {
  at::set_num_threads(kThreads);
  const double ceiling = gemm_gflops();
  torch::NoGradGuard ng;
  static auto model = dragd3d::CLIPTextModel::from_config(dragd3d::CLIPTextConfig::sd21_base(), 0);
  const int64_t batch = state.range(0);
  auto ids = torch::randint(0, 49406, {batch, 77}, torch::kInt64);
  ids.select(1, 0).fill_(49406);
  ids.select(1, 20).fill_(49407);
  model.forward(ids);  // warm-up
  double seconds = 0;
  for (auto _ : state) {
    const auto t0 = std::chrono::steady_clock::now();
    auto out = model.forward(ids);
    benchmark::DoNotOptimize(out.last_hidden_state.data_ptr());
    seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  }
  const double gflops = model.forward_flops(batch, 77) * static_cast<double>(state.iterations()) / seconds / 1e9;
  state.counters["GFLOPs"] = gflops;
  state.counters["gemm_GFLOPs"] = ceiling;
  state.counters["ratio_to_gemm"] = gflops / ceiling;
  state.counters["peak_rss_MB"] = peak_rss_mb();
  state.counters["params_M"] = static_cast<double>(model.num_parameters()) / 1e6;
}

BENCHMARK(BM_GemmFloat32_2048)->Unit(benchmark::kMillisecond)->MinTime(2.0)->UseRealTime();
BENCHMARK(BM_CLIPTextEncoderSd21Base)->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->MinTime(5.0)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
