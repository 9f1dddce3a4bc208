// Renderer timings (DESIGN §1.4 workload): 4 random views × 512², textured and lit, forward only
// (a reference render, no autograd) and forward + backward (gradient of a scalar image loss
// w.r.t. the vertex positions), for the chair case (5.5k faces) and the CGAL armadillo (52k
// faces); and the cost of several materials' textures: a 50k-face sphere with 1 or 8 materials,
// each sampling its own 1024² texture of the texture array (same workload otherwise).
// Threads: DRAGD3D_THREADS or 2 (the target machine).
//   ./build/bench/render_bench --benchmark_min_time=2
//   ./build/bench/render_bench --benchmark_filter=materials --benchmark_repetitions=5
#include <ATen/Parallel.h>
#include <benchmark/benchmark.h>
#include <torch/torch.h>

#include <Eigen/Core>
#include <cmath>
#include <cstdlib>
#include <filesystem>

#include "dragd3d/core/threads.h"
#include "dragd3d/mesh/mesh_io.h"
#include "dragd3d/render/antialias.h"
#include "dragd3d/render/interpolate.h"
#include "dragd3d/render/normals.h"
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

// The timed loops, shared by the file meshes and the generated material spheres.
void time_forward(benchmark::State& state, const RenderMesh& mesh) {
  const auto cams = views();
  torch::NoGradGuard no_grad;
  for (auto _ : state) {
    at::Tensor img = render(mesh, cams);
    benchmark::DoNotOptimize(img.data_ptr());
  }
}

void time_forward_backward(benchmark::State& state, const RenderMesh& mesh) {
  const auto cams = views();
  const torch::Tensor V0 = mesh.V.detach().clone();
  for (auto _ : state) {
    const torch::Tensor V = V0.clone().requires_grad_(true);
    const torch::Tensor img = render(mesh.with_positions(V), cams);
    img.mean().backward();
    benchmark::DoNotOptimize(V.grad().data_ptr());
  }
}

void forward(benchmark::State& state, const std::filesystem::path& path) {
  set_threads();
  RenderMesh mesh;
  if (load(path, mesh, state)) time_forward(state, mesh);
}

void forward_backward(benchmark::State& state, const std::filesystem::path& path) {
  set_threads();
  RenderMesh mesh;
  if (load(path, mesh, state)) time_forward_backward(state, mesh);
}

// Forward stages one by one (armadillo, 4 × 512²), to see where the time goes; second argument
// the backend of the operators after the rasteriser (0: the CPU kernels, 1: the tensor backend).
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
  const RenderBackend be = state.range(1) ? RenderBackend::Tensor : RenderBackend::Cpu;
  for (auto _ : state) {
    at::Tensor out;
    switch (stage) {
      case 0: out = rasterize(clip, mesh.F, 512, 512); break;
      case 1: out = interpolate(attr, rast, mesh.F, be); break;
      case 2: out = shade(surface, mesh.F, rast, light, ShadeParams{}, be); break;
      case 3: out = antialias(color, rast, clip, mesh.F, mesh.neighbors, mesh.edges, be); break;
      case 4: out = linear_to_srgb(color, be); break;
      default: out = vertex_normals(mesh.V, mesh.F, be); break;
    }
    benchmark::DoNotOptimize(out.data_ptr());
  }
}
BENCHMARK(stages)
    ->ArgsProduct({{0, 1, 2, 3, 4, 5}, {0, 1}})
    ->ArgNames({"stage", "tensor"})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

// A UV sphere of 2·125·200 = 50,000 faces ((125 + 1)·(200 + 1) vertices, the seam and the poles
// duplicated so UVs are per vertex), faces split into `materials` longitude bands, band k sampling
// layer k of a texture array of 1024² random textures.
RenderMesh textured_sphere(int materials) {
  const int stacks = 125, slices = 200;
  Eigen::MatrixXd V((stacks + 1) * (slices + 1), 3);
  for (int i = 0; i <= stacks; ++i)
    for (int j = 0; j <= slices; ++j) {
      const double th = M_PI * i / stacks, ph = 2 * M_PI * j / slices;
      V.row(i * (slices + 1) + j) << 0.5 * std::sin(th) * std::cos(ph), 0.5 * std::cos(th), 0.5 * std::sin(th) * std::sin(ph);
    }
  Eigen::MatrixXi F(2 * stacks * slices, 3);
  std::vector<int64_t> layer;
  for (int i = 0; i < stacks; ++i)
    for (int j = 0; j < slices; ++j) {
      const int a = i * (slices + 1) + j, b = a + slices + 1;
      F.row(static_cast<Eigen::Index>(layer.size())) << a, a + 1, b;
      layer.push_back(j * materials / slices);
      F.row(static_cast<Eigen::Index>(layer.size())) << a + 1, b + 1, b;
      layer.push_back(j * materials / slices);
    }
  RenderMesh mesh = make_render_mesh(V, F);
  at::Tensor uv = at::empty({V.rows(), 2}, at::kFloat);
  for (int i = 0; i <= stacks; ++i)
    for (int j = 0; j <= slices; ++j) {
      uv[i * (slices + 1) + j][0] = static_cast<float>(j) / slices * static_cast<float>(materials);  // each band spans [0, 1]
      uv[i * (slices + 1) + j][1] = 1.0f - static_cast<float>(i) / stacks;
    }
  mesh.UV = uv;
  mesh.FUV = mesh.F.clone();
  at::manual_seed(0);
  std::vector<at::Tensor> textures;
  for (int k = 0; k < materials; ++k) textures.push_back(at::rand({1024, 1024, 3}, at::kFloat));
  if (materials == 1) {
    mesh.texture = textures[0];  // the one-texture form
  } else {
    const TextureArray a = pack_textures(textures);
    mesh.texture = a.texels;
    mesh.texture_layout = a.layout;
    mesh.face_textured = at::tensor(layer, at::kLong);
  }
  return mesh;
}

void materials_forward(benchmark::State& state) {
  set_threads();
  const RenderMesh mesh = textured_sphere(static_cast<int>(state.range(0)));
  state.counters["faces"] = static_cast<double>(mesh.F.size(0));
  time_forward(state, mesh);
}

void materials_forward_backward(benchmark::State& state) {
  set_threads();
  const RenderMesh mesh = textured_sphere(static_cast<int>(state.range(0)));
  state.counters["faces"] = static_cast<double>(mesh.F.size(0));
  time_forward_backward(state, mesh);
}
BENCHMARK(materials_forward)->Arg(1)->Arg(8)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK(materials_forward_backward)->Arg(1)->Arg(8)->Unit(benchmark::kMillisecond)->UseRealTime();

BENCHMARK_CAPTURE(forward, chair, kChair)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(forward_backward, chair, kChair)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(forward, armadillo_52k, kArmadillo)->Unit(benchmark::kMillisecond)->UseRealTime();
BENCHMARK_CAPTURE(forward_backward, armadillo_52k, kArmadillo)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace

// The OpenMP wait policy of the CLI (core/threads.h): a bounded spin at a fixed thread count.
DRAGD3D_OPENMP_BOUNDED_SPIN();

int main(int argc, char** argv) {
  dragd3d::configure_allocator();  // as the CLI: large tensors stay mapped between calls
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
