// Per-iteration cost of the geometry-only DragD3D edit (deform/edit.h), as a ratio to one Poisson
// forward + adjoint solve on the same ROI measured in the same run (the floor an iteration cannot
// go below). Meshes: the chair case (ROI 2349 faces), ChineseDragon-10kv (whole mesh, ~20k
// faces) and refined_elephant (whole mesh, ~89k faces). Figures: BENCHMARKS.md, "Geometry-only edit:
// per-iteration cost".
//
//   ./build/bench/deform_bench --benchmark_counters_tabular=true
//   FOLD_GUARD=0 ./build/bench/deform_bench ...   (without the fold guard)
#include <benchmark/benchmark.h>
#include <spdlog/spdlog.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <torch/torch.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <string>

#include "dragd3d/core/threads.h"
#include "dragd3d/geometry/parallel.h"
#include "dragd3d/deform/edit.h"
#include "dragd3d/deform/edit_spec.h"
#include "dragd3d/mesh/mesh_io.h"

namespace fs = std::filesystem;
using namespace dragd3d;

namespace {

struct Case {
  Mesh mesh;
  EditSettings settings;
};

// A whole-mesh edit of a CGAL mesh: its highest vertex pulled up and sideways by 10% of the
// bounding-box diagonal.
std::unique_ptr<Case> cgal_case(const std::string& name) {
  const fs::path path = fs::path(DRAGD3D_DATA_DIR) / "cgal" / "meshes" / name;
  if (!fs::exists(path)) return nullptr;
  auto c = std::make_unique<Case>();
  c->mesh = read_mesh(path);
  const Eigen::MatrixXd& V = c->mesh.V;
  Eigen::Index top = 0;
  V.col(1).maxCoeff(&top);
  int face = -1;
  Eigen::Vector3d bary = Eigen::Vector3d::Zero();
  for (int f = 0; f < c->mesh.num_faces() && face < 0; ++f)
    for (int k = 0; k < 3; ++k)
      if (c->mesh.F(f, k) == top) face = f, bary[k] = 1;
  c->settings.normalisation = bounding_box_normalisation(V);
  SurfaceHandle h;
  h.face = face;
  h.barycentric = bary;
  h.target = V.row(top).transpose() + 0.1 * bounding_box_diagonal(V) * Eigen::Vector3d(0.6, 0.8, 0);
  c->settings.handles.push_back(h);
  return c;
}

std::unique_ptr<Case> chair_case() {
  const fs::path spec = fs::path(DRAGD3D_SHARED_DIR) / "cases" / "chair" / "edit.json";
  if (!fs::exists(spec)) return nullptr;
  auto c = std::make_unique<Case>();
  const EditSpec s = parse_edit_spec(spec);
  c->mesh = read_mesh(s.mesh);
  c->settings = resolve_edit_spec(s, c->mesh).settings;
  return c;
}

// FOLD_GUARD=0: the A/B of the fold guard (deform/fold_barrier.h) in one binary.
bool fold_guard() {
  const char* v = std::getenv("FOLD_GUARD");
  return !v || std::string(v) != "0";
}

void run(benchmark::State& state, const std::unique_ptr<Case>& c) {
  if (!c) {
    state.SkipWithError("mesh not found (../shared or data/ from scripts/setup.sh)");
    return;
  }
  EditSettings settings = c->settings;
  settings.fold_guard = fold_guard();
  Edit edit(c->mesh.V, c->mesh.F, settings);
  // The floor: one Poisson forward + adjoint on the same ROI with the same options.
  PoissonOptions po;
  po.boundary = c->settings.boundary;
  po.anchor_vertices = edit.roi().boundary_vertices;
  const PoissonSolver solver(edit.roi().V, edit.roi().F, po);
  const JacobianStack M = solver.rest_jacobians();
  const int reps = 30;
  Eigen::MatrixXd X = solver.solve(M);
  auto t0 = std::chrono::steady_clock::now();
  for (int i = 0; i < reps; ++i) {
    X = solver.solve(M);
    const JacobianStack g = solver.solve_adjoint(X, X);
    benchmark::DoNotOptimize(g.data());
  }
  const double poisson_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count() / reps;
  for (int i = 0; i < 5; ++i) edit.step();  // warm-up
  int64_t steps = 0, halvings = 0, guarded = 0;
  StageTimes sum;
  t0 = std::chrono::steady_clock::now();
  for (auto _ : state) {
    const LossTerms t = edit.step();
    benchmark::DoNotOptimize(t.total);
    halvings += t.refused_halvings;
    guarded += t.fold_active_faces + t.fold_active_creases > 0;
    sum.poisson += t.stages.poisson;
    sum.backward += t.stages.backward;
    sum.optimiser += t.stages.optimiser;
    ++steps;
  }
  const double step_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count() / std::max<int64_t>(steps, 1);
  state.counters["roi_faces"] = static_cast<double>(edit.roi().F.rows());
  state.counters["poisson_fwd_adj_ms"] = poisson_ms;
  state.counters["step_ms"] = step_ms;
  // The step's stages: forward (Jacobians, Poisson solve, losses), backward, Adan.
  const double per = 1.0 / static_cast<double>(std::max<int64_t>(steps, 1));
  state.counters["fwd_ms"] = sum.poisson * per;
  state.counters["bwd_ms"] = sum.backward * per;
  state.counters["adan_ms"] = sum.optimiser * per;
  state.counters["step_over_poisson"] = step_ms / poisson_ms;
  state.counters["it_per_s"] = 1000.0 / step_ms;
  state.counters["threads"] = at::get_num_threads();
  // The fold guard: steps halved (an extra solve each) and steps with a face or crease inside
  // its barrier, per step.
  state.counters["halvings_per_step"] = static_cast<double>(halvings) * per;
  state.counters["barrier_active"] = static_cast<double>(guarded) * per;
}

void BM_EditStep_Chair(benchmark::State& state) {
  static const auto c = chair_case();
  run(state, c);
}
void BM_EditStep_ChineseDragon10kv(benchmark::State& state) {
  static const auto c = cgal_case("ChineseDragon-10kv.off");
  run(state, c);
}
void BM_EditStep_RefinedElephant(benchmark::State& state) {
  static const auto c = cgal_case("refined_elephant.off");
  run(state, c);
}

}  // namespace

BENCHMARK(BM_EditStep_Chair)->Unit(benchmark::kMillisecond)->MinTime(2.0);
BENCHMARK(BM_EditStep_ChineseDragon10kv)->Unit(benchmark::kMillisecond)->MinTime(2.0);
BENCHMARK(BM_EditStep_RefinedElephant)->Unit(benchmark::kMillisecond)->MinTime(2.0);
// The OpenMP wait policy of the CLI (core/threads.h): a bounded spin at a fixed thread count.
DRAGD3D_OPENMP_BOUNDED_SPIN();

int main(int argc, char** argv) {
  configure_allocator();                 // as the CLI (app/main.cpp): no mmap/page-fault churn per step
  spdlog::set_default_logger(spdlog::stderr_color_mt("dragd3d"));  // stdout holds the results
  configure_threads();  // as the CLI: DRAGD3D_THREADS or the hardware's count, adaptive
  benchmark::Initialize(&argc, argv);
  benchmark::RunSpecifiedBenchmarks();
  return 0;
}
