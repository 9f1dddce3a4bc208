// Per-stage cost of one DragD3D iteration with the diffusion prior on the CPU (deform/
// diffusion_prior.h), with the tiny-sd2 golden model on the chair case: render (deformed +
// reference), VAE encode (both), UNet (one batch) + guidance, backward (VAE encoder, renderer,
// Poisson adjoint), forward geometry (Poisson) and Adan, as milliseconds and as a ratio to the
// geometry-only iteration measured in the same run. 4 views, at 64², 128² and 256² renders (with and without VAE checkpointing). The tiny
// model makes the network cheap, so this shows what the renderer and the plumbing cost; the full
// SD 2.1-base figure needs a GPU (scripts/gpu-check.sh). peak_rss_mib: the process's peak
// resident memory during the configuration's own iterations (Linux: VmHWM, reset before them);
// the allocator keeps what an earlier configuration freed, so compare configurations each in its
// own process (--benchmark_filter='PriorIteration/res:128/ckpt:1').
//
// BM_RenderStage: the prior's render stage alone — the deformed mesh rendered with autograd and
// backpropagated, the reference rendered without — at 4 × 512², for the CPU kernels and the
// tensor backend (render/render_backend.h: the code a GPU runs) side by side in one loop, on the
// CGAL armadillo (52k faces, grey) and the chair (5.5k faces, textured).
//
//   ./build/bench/prior_bench --benchmark_counters_tabular=true
//   ./build/bench/prior_bench --benchmark_filter=RenderStage --benchmark_counters_tabular=true
#include <benchmark/benchmark.h>
#include <spdlog/spdlog.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <torch/torch.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>

#include "dragd3d/core/threads.h"
#include "dragd3d/geometry/parallel.h"
#include "dragd3d/deform/diffusion_prior.h"
#include "dragd3d/diffusion/attention_backend.h"
#include "dragd3d/deform/edit.h"
#include "dragd3d/deform/edit_spec.h"
#include "dragd3d/mesh/mesh_io.h"

namespace fs = std::filesystem;
using namespace dragd3d;

namespace {

struct Chair {
  EditSpec spec;
  Mesh mesh;
  ResolvedEdit resolved;
};

const Chair* chair() {
  static const std::unique_ptr<Chair> c = [] {
    const fs::path spec = fs::path(DRAGD3D_SHARED_DIR) / "cases" / "chair" / "edit.json";
    if (!fs::exists(spec)) return std::unique_ptr<Chair>();
    auto c = std::make_unique<Chair>();
    c->spec = parse_edit_spec(spec);
    c->mesh = read_mesh(c->spec.mesh);
    c->resolved = resolve_edit_spec(c->spec, c->mesh);
    return c;
  }();
  return c.get();
}

// Linux: resets the peak resident set size (VmHWM) to the current one; false where unsupported.
bool reset_peak_rss() {
  std::ofstream f("/proc/self/clear_refs");
  f << "5";
  return static_cast<bool>(f.flush());
}

// VmHWM of /proc/self/status in MiB (0 where unreadable).
double peak_rss_mib() {
  std::ifstream f("/proc/self/status");
  for (std::string line; std::getline(f, line);)
    if (line.rfind("VmHWM:", 0) == 0) return std::stod(line.substr(6)) / 1024.0;  // kB
  return 0;
}

double time_steps(Edit& edit, benchmark::State* state, StageTimes* sum, int64_t* count) {
  for (int i = 0; i < 2; ++i) edit.step();  // warm-up
  const auto t0 = std::chrono::steady_clock::now();
  int64_t n = 0;
  auto once = [&] {
    const LossTerms t = edit.step();
    benchmark::DoNotOptimize(t.total);
    if (sum) {
      sum->render += t.stages.render;
      sum->vae_encode += t.stages.vae_encode;
      sum->unet += t.stages.unet;
      sum->backward += t.stages.backward;
      sum->poisson += t.stages.poisson;
      sum->optimiser += t.stages.optimiser;
    }
    ++n;
  };
  if (state) {
    for (auto _ : *state) once();
  } else {
    for (int i = 0; i < 20; ++i) once();
  }
  if (count) *count = n;
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count() / std::max<int64_t>(n, 1);
}

void BM_PriorIteration(benchmark::State& state) {
  const Chair* c = chair();
  const fs::path model = fs::path(DRAGD3D_SHARED_DIR) / "golden" / "sd" / "models" / "tiny-sd2";
  if (!c || !fs::exists(model)) {
    state.SkipWithError("the chair case or the tiny-sd2 model is missing (../shared)");
    return;
  }
  // Baseline in the same run: the geometry-only iteration on the same ROI.
  Edit geometry(c->mesh.V, c->mesh.F, c->resolved.settings);
  const double geometry_ms = time_steps(geometry, nullptr, nullptr, nullptr);

  DiffusionPriorSettings ps;
  ps.model_dir = model;
  ps.prompt = c->spec.prompt;
  ps.views = 4;
  ps.resolution = static_cast<int>(state.range(0));
  ps.vae_checkpointing = state.range(1) != 0;
  DiffusionPrior prior(c->mesh, c->resolved.settings.normalisation, ps);
  EditSettings es = c->resolved.settings;
  es.prior = prior.term();
  Edit edit(c->mesh.V, c->mesh.F, es);
  StageTimes sum;
  int64_t n = 0;
  const bool rss = reset_peak_rss();
  const double step_ms = time_steps(edit, &state, &sum, &n);
  if (rss) state.counters["peak_rss_mib"] = peak_rss_mib();
  const double k = 1.0 / static_cast<double>(std::max<int64_t>(n, 1));
  state.counters["render_ms"] = sum.render * k;
  state.counters["vae_enc_ms"] = sum.vae_encode * k;
  state.counters["unet_ms"] = sum.unet * k;
  state.counters["backward_ms"] = sum.backward * k;
  state.counters["poisson_ms"] = sum.poisson * k;
  state.counters["adan_ms"] = sum.optimiser * k;
  state.counters["step_ms"] = step_ms;
  state.counters["geometry_ms"] = geometry_ms;
  state.counters["step_over_geometry"] = step_ms / geometry_ms;
  state.counters["unet_batch"] = static_cast<double>(prior.last().unet_batch);
  state.counters["threads"] = at::get_num_threads();
}

void BM_RenderStage(benchmark::State& state, const fs::path& path) {
  if (!fs::exists(path)) {
    state.SkipWithError(("missing " + path.string()).c_str());
    return;
  }
  const Mesh mesh = read_mesh(path);
  const RenderMesh reference = make_render_mesh(mesh, bounding_box_normalisation(mesh.V));
  const std::vector<Camera> cams = RandomViewSampler(0).sample(4);  // 512², DESIGN §1.6
  const at::Tensor V0 = reference.V.detach().clone();
  auto stage = [&](RenderBackend backend) {
    RenderOptions opt;  // the prior's training renders: black background, antialiased
    opt.backend = backend;
    const auto t0 = std::chrono::steady_clock::now();
    const at::Tensor V = V0.clone().requires_grad_(true);
    render(reference.with_positions(V), cams, opt).mean().backward();
    {
      torch::NoGradGuard no_grad;
      benchmark::DoNotOptimize(render(reference, cams, opt).data_ptr());
    }
    benchmark::DoNotOptimize(V.grad().data_ptr());
    return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  };
  stage(RenderBackend::Cpu);  // warm-up
  stage(RenderBackend::Tensor);
  double cpu = 0, tensor = 0;
  int64_t n = 0;
  for (auto _ : state) {
    cpu += stage(RenderBackend::Cpu);
    tensor += stage(RenderBackend::Tensor);
    ++n;
  }
  state.counters["faces"] = static_cast<double>(mesh.num_faces());
  state.counters["cpu_ms"] = cpu / static_cast<double>(std::max<int64_t>(n, 1));
  state.counters["tensor_ms"] = tensor / static_cast<double>(std::max<int64_t>(n, 1));
  state.counters["tensor_over_cpu"] = tensor / std::max(cpu, 1e-9);
  state.counters["threads"] = at::get_num_threads();
}

}  // namespace

BENCHMARK_CAPTURE(BM_RenderStage, armadillo_52k, fs::path(DRAGD3D_DATA_DIR) / "cgal" / "meshes" / "armadillo.off")
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->MinTime(3.0);
BENCHMARK_CAPTURE(BM_RenderStage, chair, fs::path(DRAGD3D_SHARED_DIR) / "cases" / "chair" / "mesh.obj")
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->MinTime(3.0);

BENCHMARK(BM_PriorIteration)
    ->ArgNames({"res", "ckpt"})
    ->Args({64, 0})
    ->Args({128, 0})
    ->Args({128, 1})
    ->Args({256, 0})
    ->Unit(benchmark::kMillisecond)
    ->MinTime(3.0);

// The OpenMP wait policy of the CLI (core/threads.h): a bounded spin at a fixed thread count.
DRAGD3D_OPENMP_BOUNDED_SPIN();

int main(int argc, char** argv) {
  configure_allocator();  // as the CLI
  spdlog::set_default_logger(spdlog::stderr_color_mt("dragd3d"));  // stdout holds the results
  configure_threads();  // as the CLI: DRAGD3D_THREADS or the hardware's count, adaptive
  // WINOGRAD_GRADIENTS=0: the VAE encoder's forward + backward with LibTorch's direct
  // convolutions, as before issue 40 (the A/B in one binary; CPU, AVX-512).
  if (const char* v = std::getenv("WINOGRAD_GRADIENTS"); v && std::string(v) == "0") set_winograd_gradients(false);
  benchmark::Initialize(&argc, argv);
  benchmark::RunSpecifiedBenchmarks();
  return 0;
}
