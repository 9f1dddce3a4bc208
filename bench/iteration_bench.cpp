// One full DragD3D iteration with the diffusion prior on the SD 2.1-base architecture with RANDOM
// weights (no real weights are needed): Edit::step's per-stage times (render, VAE encode, UNet +
// guidance, backward, Poisson, Adan) and the geometry-only iteration of the same edit, measured
// in the same run. This is the iteration scripts/gpu-check.sh times on a CUDA GPU (4 views at
// 512², one UNet batch of all samples, bfloat16); prior_bench times the tiny golden model instead.
//
//   iteration_bench [--device=cpu|cuda] [--dtype=float32|bfloat16|float16] [--views=4] [--res=512]
//                   [--iters=5] [--threads=N] [--spec=EDIT.json] [--vae-checkpointing=0|1]
//                   [--render-backend=auto|cpu|tensor] [--rasterizer=auto|cpu|cuda]
//                   [--winograd-gradients=0|1]
//
// --spec: the edit whose mesh, region and handles are used (default: the paper's chair in
// ../shared/cases, else examples/elephant_trunk.json once scripts/setup.sh has extracted its mesh).
// The five view prompts' text states are random too: the text encoder runs once per edit, not per
// iteration. One warm-up step is not timed. A markdown table is printed last, then the peak
// memory and the host↔device traffic per iteration: every aten::copy_ between two devices (where
// .to(), .cpu() and .cuda() end) and every item() of a device tensor, counted by a RecordFunction
// callback during the timed steps. --winograd-gradients=0: the VAE encoder's forward + backward
// with LibTorch's direct convolutions, as before issue 40 (the A/B in one binary; CPU, AVX-512).
#include <ATen/record_function.h>
#include <torch/torch.h>

#include <sys/resource.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <string>
#include <utility>
#include <vector>

#include "dragd3d/core/check.h"
#include "dragd3d/core/error.h"
#include "dragd3d/core/threads.h"
#include "dragd3d/deform/diffusion_prior.h"
#include "dragd3d/diffusion/attention_backend.h"
#include "dragd3d/deform/edit.h"
#include "dragd3d/deform/edit_spec.h"
#include "dragd3d/mesh/mesh_io.h"

#if defined(DRAGD3D_BENCH_CUDA)
#include <c10/cuda/CUDACachingAllocator.h>
#endif

namespace fs = std::filesystem;
using namespace dragd3d;

namespace {

struct Flags {
  std::string device = "cpu", dtype = "float32", render_backend = "auto", rasterizer = "auto";
  int views = 4, res = 512, iters = 5, threads = 0;
  bool vae_checkpointing = false;
  fs::path spec;
};

bool take(const char* arg, const char* name, std::string& value) {
  const size_t n = std::strlen(name);
  if (std::strncmp(arg, name, n) != 0 || arg[n] != '=') return false;
  value = arg + n + 1;
  return true;
}

int to_int(const std::string& flag, const std::string& v, int min) {
  char* end = nullptr;
  const long n = std::strtol(v.c_str(), &end, 10);
  if (v.empty() || *end != '\0' || n < min)
    throw InvalidInput(fmt::format("--{}={}: expected an integer >= {}", flag, v, min));
  return static_cast<int>(n);
}

Flags parse(int argc, char** argv) {
  Flags f;
  for (int i = 1; i < argc; ++i) {
    std::string v;
    if (take(argv[i], "--device", v)) f.device = v;
    else if (take(argv[i], "--dtype", v)) f.dtype = v;
    else if (take(argv[i], "--views", v)) f.views = to_int("views", v, 1);
    else if (take(argv[i], "--res", v)) f.res = to_int("res", v, 8);
    else if (take(argv[i], "--iters", v)) f.iters = to_int("iters", v, 1);
    else if (take(argv[i], "--threads", v)) f.threads = to_int("threads", v, 1);
    else if (take(argv[i], "--vae-checkpointing", v)) f.vae_checkpointing = to_int("vae-checkpointing", v, 0) != 0;
    else if (take(argv[i], "--spec", v)) f.spec = v;
    else if (take(argv[i], "--render-backend", v)) f.render_backend = v;
    else if (take(argv[i], "--rasterizer", v)) f.rasterizer = v;
    else if (take(argv[i], "--winograd-gradients", v)) set_winograd_gradients(to_int("winograd-gradients", v, 0) != 0);
    else throw InvalidInput(fmt::format("unknown argument '{}' (see the comment at the top of bench/iteration_bench.cpp)", argv[i]));
  }
  if (f.spec.empty()) {
    const fs::path chair = fs::path(DRAGD3D_SHARED_DIR) / "cases" / "chair" / "edit.json";
    const fs::path elephant = fs::path(DRAGD3D_DATA_DIR) / ".." / "examples" / "elephant_trunk.json";
    if (fs::exists(chair)) f.spec = chair;
    else if (fs::exists(fs::path(DRAGD3D_DATA_DIR) / "cgal" / "meshes" / "elephant.off")) f.spec = elephant;
    else throw InvalidInput("no edit to time: neither ../shared/cases/chair nor data/cgal (scripts/setup.sh) is there; pass --spec=EDIT.json");
  }
  return f;
}

// Copies counted by count_copies(): between two devices (bytes of the source), and within one.
std::atomic<int64_t> g_cross_copies{0}, g_cross_bytes{0}, g_local_copies{0};

std::unique_ptr<at::ObserverContext> count_copies(const at::RecordFunction& fn) {
  const char* name = fn.name();
  const auto in = fn.inputs();
  if (std::strcmp(name, "aten::copy_") == 0 && in.size() >= 2 && in[0].isTensor() && in[1].isTensor()) {
    const at::Tensor& dst = in[0].toTensor();
    const at::Tensor& src = in[1].toTensor();
    if (dst.device() != src.device()) {
      ++g_cross_copies;
      g_cross_bytes += static_cast<int64_t>(src.numel()) * static_cast<int64_t>(src.element_size());
    } else {
      ++g_local_copies;
    }
  } else if (std::strcmp(name, "aten::_local_scalar_dense") == 0 && !in.empty() && in[0].isTensor() &&
             !in[0].toTensor().device().is_cpu()) {
    ++g_cross_copies;
    g_cross_bytes += static_cast<int64_t>(in[0].toTensor().element_size());
  }
  return nullptr;
}

double peak_rss_gib() {
  rusage ru{};
  getrusage(RUSAGE_SELF, &ru);
  return static_cast<double>(ru.ru_maxrss) / (1024.0 * 1024.0);
}

/// Runs `iters` timed steps after one untimed one: the mean wall time and stage times per step.
std::pair<double, StageTimes> time_steps(Edit& edit, int iters) {
  edit.step();
  g_cross_copies = g_cross_bytes = g_local_copies = 0;
  StageTimes sum;
  double wall = 0;
  for (int i = 0; i < iters; ++i) {
    const LossTerms t = edit.step();
    if (!std::isfinite(t.total)) throw InvalidInput(fmt::format("iteration {}: the loss is {}", t.iteration, t.total));
    wall += t.milliseconds;
    for (auto [to, from] : {std::pair{&sum.render, t.stages.render}, {&sum.vae_encode, t.stages.vae_encode},
                            {&sum.unet, t.stages.unet}, {&sum.backward, t.stages.backward},
                            {&sum.poisson, t.stages.poisson}, {&sum.optimiser, t.stages.optimiser}})
      *to += from / iters;
  }
  return {wall / iters, sum};
}

int run(const Flags& f) {
  configure_allocator();  // as the CLI
  at::set_num_threads(f.threads > 0 ? f.threads : thread_count());
  const EditSpec spec = parse_edit_spec(f.spec);
  const Mesh mesh = read_mesh(spec.mesh);
  const ResolvedEdit resolved = resolve_edit_spec(spec, mesh);
  std::printf("edit %s: %lld vertices, %lld faces; %s %s, %d views at %d², %d threads\n", f.spec.string().c_str(),
              static_cast<long long>(mesh.V.rows()), static_cast<long long>(mesh.F.rows()), f.device.c_str(),
              f.dtype.c_str(), f.views, f.res, at::get_num_threads());
  std::fflush(stdout);

  // Baseline in the same run: the geometry-only iteration on the same region.
  EditSettings geometry_settings = resolved.settings;
  geometry_settings.prior = nullptr;
  Edit geometry(mesh.V, mesh.F, geometry_settings);
  const double geometry_ms = time_steps(geometry, f.iters).first;

  DiffusionPriorSettings ps;
  ps.prompt = spec.prompt;
  ps.views = f.views;
  ps.resolution = f.res;
  ps.device = f.device;
  ps.dtype = f.dtype;
  ps.vae_checkpointing = f.vae_checkpointing;
  ps.render.backend = parse_render_backend(f.render_backend, "--render-backend");
  ps.render.rasterizer = parse_rasterizer(f.rasterizer, "--rasterizer");
  ps.seed = spec.seed;
  DiffusionPrior::check_settings(ps);
  std::printf("building SD 2.1-base with random weights (UNet, VAE) on %s\n", f.device.c_str());
  std::fflush(stdout);
  const auto unet_config = UNet2DConditionConfig::sd21_base();
  torch::manual_seed(2);
  const auto text_states = [&] { return torch::randn({77, unet_config.cross_attention_dim}); };
  ViewPromptEmbeddings embeddings;
  for (at::Tensor* t : {&embeddings.uncond, &embeddings.prompt, &embeddings.front, &embeddings.side, &embeddings.back})
    *t = text_states();
  DiffusionPriorModels models{UNet2DConditionModel::from_config(unet_config, 0),
                              AutoencoderKL::from_config(AutoencoderKLConfig::sd_vae(), 1),
                              SchedulerConfig::stable_diffusion(), std::move(embeddings)};
  DiffusionPrior prior(mesh, resolved.settings.normalisation, ps, std::move(models));
  EditSettings es = resolved.settings;
  es.prior = prior.term();
  es.device = f.device;
  Edit edit(mesh.V, mesh.F, es);
  const at::CallbackHandle copy_counter =
      at::addGlobalCallback(at::RecordFunctionCallback(count_copies).needsInputs(true).scopes({at::RecordScope::FUNCTION}));
  const auto [step_ms, st] = time_steps(edit, f.iters);
  at::removeCallback(copy_counter);

  const double stages = st.render + st.vae_encode + st.unet + st.backward + st.poisson + st.optimiser;
  std::printf("\n## One DragD3D iteration, SD 2.1-base (random weights), %s %s, %d views at %d², UNet batch %lld, "
              "mean of %d steps; render backend %s, rasterizer %s, VAE checkpointing %s\n\n",
              f.device.c_str(), f.dtype.c_str(), f.views, f.res, static_cast<long long>(prior.last().unet_batch),
              f.iters, f.render_backend.c_str(), f.rasterizer.c_str(), f.vae_checkpointing ? "on" : "off");
  std::printf("| stage | ms per iteration | share |\n|---|---:|---:|\n");
  const std::pair<const char*, double> rows[] = {
      {"render (deformed + reference)", st.render},   {"VAE encode (deformed + reference)", st.vae_encode},
      {"UNet (one batch) + guidance", st.unet},       {"backward (VAE, renderer, Poisson adjoint)", st.backward},
      {"Poisson (forward)", st.poisson},              {"Adan", st.optimiser},
      {"other (losses, bookkeeping)", step_ms - stages}};
  for (const auto& [name, ms] : rows) std::printf("| %s | %.1f | %.1f%% |\n", name, ms, 100.0 * ms / step_ms);
  std::printf("| **iteration** | **%.1f** | 100%% |\n", step_ms);
  std::printf("| geometry-only iteration (same run) | %.1f | |\n", geometry_ms);
  std::printf("\nthe iteration costs %.1f× the geometry-only one\n", step_ms / geometry_ms);
  std::printf("\n%.2f iterations per second; a 2000-iteration edit would take %.1f min\n", 1000.0 / step_ms,
              2000.0 * step_ms / 60000.0);
  std::printf("\npeak RSS %.2f GiB\n", peak_rss_gib());
  std::printf("host<->device per iteration: %.1f copies, %.1f KiB (device-local copies: %.1f)\n",
              static_cast<double>(g_cross_copies) / f.iters, static_cast<double>(g_cross_bytes) / 1024.0 / f.iters,
              static_cast<double>(g_local_copies) / f.iters);
#if defined(DRAGD3D_BENCH_CUDA)
  if (f.device.rfind("cuda", 0) == 0) {
    // allocated_bytes[0] is StatType::AGGREGATE (an enum whose namespace moved between versions).
    const auto stats = c10::cuda::CUDACachingAllocator::getDeviceStats(0);
    std::printf("peak GPU memory %.2f GiB (allocated by tensors; the caching allocator's reserve is more)\n",
                static_cast<double>(stats.allocated_bytes[0].peak) / (1024.0 * 1024.0 * 1024.0));
  }
#endif
  return 0;
}

}  // namespace

// The OpenMP wait policy of the CLI (core/threads.h): a bounded spin at a fixed thread count.
DRAGD3D_OPENMP_BOUNDED_SPIN();

int main(int argc, char** argv) {
  try {
    return run(parse(argc, argv));
  } catch (const std::exception& e) {
    std::fprintf(stderr, "iteration_bench: %s\n", e.what());
    return 1;
  }
}
