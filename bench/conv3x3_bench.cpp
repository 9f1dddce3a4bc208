// The 3×3 convolution of the diffusion models (diffusion/conv2d.h) by shape: LibTorch's direct
// convolution against the Winograd path, without gradient and with frozen weights under autograd
// (forward + the input gradient), as milliseconds and their ratio, measured alternately in one
// process. What the channel bound of the Winograd path (kWinogradMinChannels in conv2d.cpp) rests on:
// the VAE encoder's shapes of SD (128-512 channels) and of the tiny golden models (8-16).
//
//   ./build/bench/conv3x3_bench [--benchmark_filter=...]     (DRAGD3D_THREADS=N: the thread count)
#include <benchmark/benchmark.h>
#include <torch/torch.h>

#include <chrono>
#include <tuple>

#include "dragd3d/core/threads.h"
#include "dragd3d/diffusion/attention_backend.h"
#include "dragd3d/diffusion/conv2d.h"
#include "dragd3d/geometry/parallel.h"

namespace {

using namespace dragd3d;

// One call of the shape: forward alone (no gradient), or forward + backward of a given gradient.
double call_ms(torch::nn::Conv2d& layer, const at::Tensor& x, const at::Tensor& g, bool backward) {
  const auto t0 = std::chrono::steady_clock::now();
  if (backward) {
    auto xi = x.detach().requires_grad_(true);
    diffusers::conv2d(layer, xi).backward(g);
    benchmark::DoNotOptimize(xi.grad().data_ptr());
  } else {
    torch::NoGradGuard no_grad;
    benchmark::DoNotOptimize(diffusers::conv2d(layer, x).data_ptr());
  }
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

void BM_Conv3x3(benchmark::State& state) {
  const int64_t C = state.range(0), O = state.range(1), size = state.range(2);
  const bool backward = state.range(3) != 0;
  torch::manual_seed(0);
  torch::nn::Conv2d layer(torch::nn::Conv2dOptions(C, O, 3).padding(1));
  for (auto& p : layer->parameters()) p.requires_grad_(false);
  const auto x = torch::randn({1, C, size, size});
  const auto g = torch::randn({1, O, size, size});
  const auto path = [&](bool winograd) {
    set_winograd_convolutions(winograd);
    set_winograd_gradients(winograd);
    const double ms = call_ms(layer, x, g, backward);
    set_winograd_convolutions(true);
    set_winograd_gradients(true);
    return ms;
  };
  path(false);  // warm-up: oneDNN's kernels, the kept weights
  path(true);
  double direct = 0, winograd = 0;
  int64_t n = 0;
  for (auto _ : state) {
    direct += path(false);
    winograd += path(true);
    ++n;
  }
  state.counters["direct_ms"] = direct / static_cast<double>(n);
  state.counters["winograd_ms"] = winograd / static_cast<double>(n);
  state.counters["winograd_over_direct"] = winograd / direct;
  state.counters["winograd_taken"] = diffusers::detail::winograd_available() ? 1 : 0;
}

void shapes(benchmark::internal::Benchmark* b) {
  b->ArgNames({"C", "O", "size", "backward"});
  for (int backward : {0, 1}) {
    for (auto [C, O, size] : {std::tuple{3, 128, 512}, {128, 128, 512}, {256, 256, 256}, {512, 512, 128},
                              {512, 512, 64}, {3, 8, 256}, {8, 8, 256}, {16, 16, 128}, {16, 16, 64}, {32, 32, 256},
                              {64, 64, 256}})
      b->Args({C, O, size, backward});
  }
}

}  // namespace

BENCHMARK(BM_Conv3x3)->Apply(shapes)->Unit(benchmark::kMillisecond)->UseRealTime()->MinTime(0.5);

// The OpenMP wait policy of the CLI (core/threads.h): a bounded spin at a fixed thread count.
DRAGD3D_OPENMP_BOUNDED_SPIN();

int main(int argc, char** argv) {
  configure_allocator();  // as the CLI
  configure_threads();    // as the CLI: DRAGD3D_THREADS or the hardware's count
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
