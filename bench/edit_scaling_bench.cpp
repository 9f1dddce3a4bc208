// How a geometry-only edit's wait grows with the mesh: CGAL's elephant.off refined by 0, 2, 3 and 4
// midpoint subdivisions (5.5k, 89k, 356k, 1.42M faces; midpoint subdivision keeps the original
// vertex indices, so examples/elephant_trunk.json's handle and sphere region apply at every size).
// Each size is made here, written to a temporary OFF file and read back (the read is part of what
// a user waits for); nothing is kept.
//
// BM_TimeToFirstIteration: read, spec resolution, the Edit's set-up (ROI extraction, operators and
// factorisation, regulariser data) and the first step, each in seconds and per face of the mesh
// (µs/face): a µs/face column that rises faster than log n shows a super-linear stage.
// BM_EditIteration: the steps per second after the first, with the step's stages (forward:
// Jacobians, Poisson solve, losses; backward; optimiser) in ms and ns per region face, and as a
// ratio to one Poisson forward + adjoint solve on the same ROI (the floor an iteration cannot go
// below). Figures: BENCHMARKS.md "Large meshes".
//
//   ./build/bench/edit_scaling_bench --benchmark_counters_tabular=true
//   SPLIT_SOLVE_MIN_VERTICES=1000000000 ./build/bench/edit_scaling_bench ...   (without the split solve)
//   NESTED_DISSECTION_MIN_VERTICES=1000000000 ./build/bench/edit_scaling_bench ...   (AMD at every size)
//   FOLD_GUARD=0 ./build/bench/edit_scaling_bench ...   (without the fold guard)
#include <benchmark/benchmark.h>
#include <spdlog/spdlog.h>
#include <torch/torch.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <memory>
#include <string>

#include "dragd3d/core/threads.h"
#include "dragd3d/deform/edit.h"
#include "dragd3d/deform/edit_spec.h"
#include "dragd3d/geometry/parallel.h"
#include "dragd3d/geometry/poisson.h"
#include "dragd3d/mesh/mesh_io.h"
#include "support/mesh_gen.h"

namespace fs = std::filesystem;
using namespace dragd3d;

namespace {

using Clock = std::chrono::steady_clock;
double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

const fs::path kSpec = fs::path(DRAGD3D_SOURCE_DIR) / "examples" / "elephant_trunk.json";
const fs::path kElephant = fs::path(DRAGD3D_DATA_DIR) / "cgal" / "meshes" / "elephant.off";

// The refined elephant as a file in the temporary folder (made once per size, removed at exit).
struct RefinedMesh {
  fs::path path;
  int64_t faces = 0;
  ~RefinedMesh() {
    std::error_code ec;
    if (!path.empty()) fs::remove(path, ec);
  }
};

const RefinedMesh* refined(int subdivisions) {
  static std::map<int, std::unique_ptr<RefinedMesh>> cache;
  auto& slot = cache[subdivisions];
  if (!slot) {
    const Mesh base = read_mesh(kElephant);
    Mesh mesh;  // positions and triangles only: the file's polygons do not survive subdivision
    mesh.V = base.V;
    mesh.F = base.F;
    for (int i = 0; i < subdivisions; ++i) test::subdivide_midpoint(mesh.V, mesh.F);
    slot = std::make_unique<RefinedMesh>();
    slot->faces = mesh.num_faces();
    slot->path = fs::temp_directory_path() /
                 ("dragd3d_edit_scaling_" + std::to_string(::getpid()) + "_" + std::to_string(subdivisions) + ".off");
    write_mesh(mesh, slot->path);
  }
  return slot.get();
}

EditSpec elephant_spec(const fs::path& mesh) {
  EditSpec spec = parse_edit_spec(kSpec);
  spec.mesh = mesh;
  return spec;
}

// FOLD_GUARD=0: the A/B of the fold guard (deform/fold_barrier.h) in one binary.
bool fold_guard() {
  const char* v = std::getenv("FOLD_GUARD");
  return !v || std::string(v) != "0";
}

EditSettings elephant_settings(const fs::path& mesh_path, const Mesh& mesh) {
  EditSettings s = resolve_edit_spec(elephant_spec(mesh_path), mesh).settings;
  s.fold_guard = fold_guard();
  return s;
}

bool inputs_missing(benchmark::State& state) {
  if (fs::exists(kElephant)) return false;
  state.SkipWithError("data/cgal/meshes/elephant.off not found (run scripts/setup.sh)");
  return true;
}

void BM_TimeToFirstIteration(benchmark::State& state) {
  if (inputs_missing(state)) return;
  const RefinedMesh* file = refined(static_cast<int>(state.range(0)));
  double read = 0, resolve = 0, setup = 0, first = 0;
  SetupTimes stages;
  int64_t region = 0;
  for (auto _ : state) {
    auto t0 = Clock::now();
    const Mesh mesh = read_mesh(file->path);
    read = seconds_since(t0);
    t0 = Clock::now();
    const ResolvedEdit resolved = resolve_edit_spec(elephant_spec(file->path), mesh);
    resolve = seconds_since(t0);
    t0 = Clock::now();
    EditSettings settings = resolved.settings;
    settings.fold_guard = fold_guard();
    Edit edit(mesh.V, mesh.F, settings);
    setup = seconds_since(t0);
    t0 = Clock::now();
    benchmark::DoNotOptimize(edit.step());
    first = seconds_since(t0);
    region = edit.roi().F.rows();
    stages = edit.setup_times();
  }
  const double total = read + resolve + setup + first, per_face = 1e6 / static_cast<double>(file->faces);
  state.counters["faces"] = static_cast<double>(file->faces);
  state.counters["region_faces"] = static_cast<double>(region);
  state.counters["read_s"] = read;
  state.counters["resolve_s"] = resolve;
  state.counters["setup_s"] = setup;
  state.counters["submesh_s"] = stages.submesh / 1000;
  state.counters["factor_s"] = stages.factorisation / 1000;
  state.counters["reg_data_s"] = stages.regulariser / 1000;
  state.counters["first_step_s"] = first;
  state.counters["total_s"] = total;
  state.counters["total_us_per_face"] = total * per_face;
  state.counters["setup_us_per_face"] = setup * per_face;
}

void BM_EditIteration(benchmark::State& state) {
  if (inputs_missing(state)) return;
  const RefinedMesh* file = refined(static_cast<int>(state.range(0)));
  const Mesh mesh = read_mesh(file->path);
  Edit edit(mesh.V, mesh.F, elephant_settings(file->path, mesh));
  // The floor: one Poisson forward + adjoint solve on the same ROI with the same options (an
  // iteration needs exactly these two), timed before the steps.
  PoissonOptions po;
  po.boundary = edit.settings().boundary;
  po.anchor_vertices = edit.roi().boundary_vertices;
  const PoissonSolver solver(edit.roi().V, edit.roi().F, po);
  const JacobianStack M = solver.rest_jacobians();
  Eigen::MatrixXd X = solver.solve(M);
  const int reps = 5;
  auto t0 = Clock::now();
  for (int i = 0; i < reps; ++i) {
    X = solver.solve(M);
    benchmark::DoNotOptimize(solver.solve_adjoint(X, X).data());
  }
  const double solves_ms = 1000 * seconds_since(t0) / reps;
  edit.step();  // the first step allocates what the others reuse
  StageTimes sum;
  double ms = 0;
  int64_t steps = 0, halvings = 0, guarded = 0;
  for (auto _ : state) {
    const LossTerms t = edit.step();
    halvings += t.refused_halvings;
    guarded += t.fold_active_faces + t.fold_active_creases > 0;
    ms += t.milliseconds;
    sum.poisson += t.stages.poisson;
    sum.backward += t.stages.backward;
    sum.optimiser += t.stages.optimiser;
    ++steps;
  }
  const double region = static_cast<double>(edit.roi().F.rows()), n = static_cast<double>(steps);
  state.counters["faces"] = static_cast<double>(file->faces);
  state.counters["region_faces"] = region;
  state.counters["it_per_s"] = 1000.0 * n / ms;
  state.counters["step_ms"] = ms / n;
  state.counters["poisson_ms"] = sum.poisson / n;
  state.counters["backward_ms"] = sum.backward / n;
  state.counters["optimiser_ms"] = sum.optimiser / n;
  state.counters["step_ns_per_region_face"] = 1e6 * ms / n / region;
  state.counters["solves_ms"] = solves_ms;
  state.counters["factor_nnz"] = solver.factor_nonzeros();
  state.counters["step_over_solves"] = ms / n / solves_ms;
  // The fold guard: steps halved (an extra solve each) and steps with a face or crease inside
  // its barrier, per step.
  state.counters["halvings_per_step"] = static_cast<double>(halvings) / n;
  state.counters["barrier_active"] = static_cast<double>(guarded) / n;
}

}  // namespace

BENCHMARK(BM_TimeToFirstIteration)->ArgName("subdivisions")->Arg(0)->Arg(2)->Arg(3)->Arg(4)
    ->Iterations(1)->Unit(benchmark::kSecond);
BENCHMARK(BM_EditIteration)->ArgName("subdivisions")->Arg(0)->Arg(2)->Arg(3)->Arg(4)
    ->MinTime(2.0)->Unit(benchmark::kMillisecond);

// The OpenMP wait policy of the CLI (core/threads.h): a bounded spin at a fixed thread count.
DRAGD3D_OPENMP_BOUNDED_SPIN();

int main(int argc, char** argv) {
  configure_allocator();  // as the CLI (app/main.cpp): no mmap/page-fault churn per step
  spdlog::set_level(spdlog::level::warn);
  configure_threads();    // as the CLI: DRAGD3D_THREADS or the hardware's count, adaptive
  // The A/B of the split Poisson solve (geometry/poisson.h): SPLIT_SOLVE_MIN_VERTICES=N.
  if (const char* v = std::getenv("SPLIT_SOLVE_MIN_VERTICES")) dragd3d::detail::set_split_solve_min_vertices(std::atoi(v));
  if (const char* v = std::getenv("NESTED_DISSECTION_MIN_VERTICES"))
    dragd3d::detail::set_nested_dissection_min_vertices(std::atoi(v));
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
