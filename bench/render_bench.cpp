// Renderer timings (DESIGN §1.4 workload): 4 random views × 512², textured and lit, forward only
// (a reference render, no autograd) and forward + backward (gradient of a scalar image loss
// w.r.t. the vertex positions), for the chair case (5.5k faces) and the CGAL armadillo (52k
// faces). Threads: DRAGD3D_THREADS or 2 (the target machine).
//   ./build/bench/render_bench --benchmark_min_time=2
#include <ATen/Parallel.h>
#include <benchmark/benchmark.h>
#include <torch/torch.h>

#include <cstdlib>
#include <filesystem>

#include "dragd3d/core/threads.h"
#include "dragd3d/mesh/mesh_io.h"
#include "dragd3d/render/antialias.h"
#include "dragd3d/render/interpolate.h"
#include "dragd3d/render/rasterize.h"
#include "dragd3d/render/renderer.h"
#include "dragd3d/render/shade.h"
#include "dragd3d/render/texture.h"

namespace {

using namespace dragd3d;

const std::filesystem::path kChair = std::filesystem::path(DRAGD3D_SHARED_DIR) / "cases/chair/mesh.obj";
const std::filesystem::path kArmadillo = std::filesystem::path(DRAGD3D_DATA_DIR) / "cgal/meshes/armadillo.off";

void set_threads() {
  const char* env = std::getenv("DRAGD3D_THREADS");
  at::set_num_threads(env ? std::atoi(env) : 2);
}

bool load(const std::filesystem::path& path, RenderMesh& out, benchmark::State& state) {
  if (!std::filesystem::exists(path)) {
    state.SkipWithError(("missing " + path.string()).c_str());
    return false;
  }
  const Mesh mesh = read_mesh(path);
  out = make_render_mesh(mesh, bounding_box_normalisation(mesh.V));
  state.counters["faces"] = static_cast<double>(mesh.num_faces());
  return true;
}

std::vector<Camera> views() { return RandomViewSampler(0).sample(4); }

void forward(benchmark::State& state, const std::filesystem::path& path) {
  set_threads();
  RenderMesh mesh;
  if (!load(path, mesh, state)) return;
  const auto cams = views();
  torch::NoGradGuard no_grad;
  for (auto _ : state) {
    at::Tensor img = render(mesh, cams);
    benchmark::DoNotOptimize(img.data_ptr());
  }
}

void forward_backward(benchmark::State& state, const std::filesystem::path& path) {
  set_threads();
  RenderMesh mesh;
  if (!load(path, mesh, state)) return;
  const auto cams = views();
  const torch::Tensor V0 = mesh.V.detach().clone();
  for (auto _ : state) {
    const torch::Tensor V = V0.clone().requires_grad_(true);
    const torch::Tensor img = render(mesh.with_positions(V), cams);
    img.mean().backward();
    benchmark::DoNotOptimize(V.grad().data_ptr());
  }
}

// Forward stages one by one (armadillo, 4 × 512²), to see where the time goes.
void stages(benchmark::State& state) {
  set_threads();
  RenderMesh mesh;
  if (!load(kArmadillo, mesh, state)) return;
  const auto cams = views();
  torch::NoGradGuard no_grad;
  const at::Tensor clip = transform_to_clip(mesh.V, camera_matrices(cams, at::kFloat));
  const at::Tensor rast = rasterize(clip, mesh.F, 512, 512);
  const at::Tensor attr = at::cat({mesh.V, mesh.V}, 1);
  const at::Tensor light = at::zeros({4, 3}, at::kDouble) + 3.0;
  SurfaceAttributes surface;  // as render(): vertex normals (here the positions), face albedo
  surface.positions = mesh.V;
  surface.normals = mesh.V;
  surface.albedo = mesh.face_albedo;
  const at::Tensor color = shade(surface, mesh.F, rast, light, ShadeParams{});
  const int stage = static_cast<int>(state.range(0));
  for (auto _ : state) {
    at::Tensor out;
    switch (stage) {
      case 0: out = rasterize(clip, mesh.F, 512, 512); break;
      case 1: out = interpolate(attr, rast, mesh.F); break;
      case 2: out = shade(surface, mesh.F, rast, light, ShadeParams{}); break;
      case 3: out = antialias(color, rast, clip, mesh.F, mesh.neighbors, mesh.edges); break;
      default: out = linear_to_srgb(color); break;
    }
    benchmark::DoNotOptimize(out.data_ptr());
  }
}
BENCHMARK(stages)->DenseRange(0, 4)->Unit(benchmark::kMillisecond)->UseRealTime();

BENCHMARK_CAPTURE(forward, chair, kChair)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(forward_backward, chair, kChair)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(forward, armadillo_52k, kArmadillo)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(forward_backward, armadillo_52k, kArmadillo)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace

int main(int argc, char** argv) {
  dragd3d::configure_allocator();  // as the CLI: large tensors stay mapped between calls
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
