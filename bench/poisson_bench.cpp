// Poisson solve benchmarks (issue: foundation). For ~3k, ~10k, ~100k and ~500k faces: the
// factorisation, one iteration (forward + adjoint, 3 right-hand sides each), and two raw CHOLMOD
// solves as the baseline the iteration is compared against (counter "ratio_to_2_raw", wall time).
//   build/bench/poisson_bench --benchmark_counters_tabular=true   (DRAGD3D_THREADS=1 for one thread)
#include <ATen/Parallel.h>
#include <benchmark/benchmark.h>

#include <time.h>

#include <filesystem>
#include <map>

#include "dragd3d/core/threads.h"
#include "dragd3d/geometry/poisson.h"
#include "dragd3d/mesh/mesh_io.h"
#include "support/mesh_gen.h"

namespace {

struct Case {
  const char* file;
  int subdivisions;
};

// elk 3.3k, homer 9.9k, refined_elephant 89k, man 35k × 16 = 560k faces.
const std::map<int, Case> kCases = {{3, {"elk.off", 0}},
                                    {10, {"homer.off", 0}},
                                    {100, {"refined_elephant.off", 0}},
                                    {500, {"man.off", 2}}};

// Wall time: the face loops of an iteration run on up to two threads, so this thread's CPU time
// would not see their other half. The two raw solves (single-threaded CHOLMOD) are timed the
// same way in the same loop, so both share whatever else runs on the machine.
double wall_seconds() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

bool load(int key, Eigen::MatrixXd& V, Eigen::MatrixXi& F, benchmark::State& state) {
  const auto path = std::filesystem::path(DRAGD3D_DATA_DIR) / "cgal/meshes" / kCases.at(key).file;
  if (!std::filesystem::exists(path)) {
    state.SkipWithError(("mesh not found: " + path.string() + " (run scripts/setup.sh)").c_str());
    return false;
  }
  const dragd3d::Mesh mesh = dragd3d::read_mesh(path);
  V = mesh.V;
  F = mesh.F;
  for (int i = 0; i < kCases.at(key).subdivisions; ++i) dragd3d::test::subdivide_midpoint(V, F);
  state.counters["faces"] = static_cast<double>(F.rows());
  return true;
}

void BM_PoissonFactor(benchmark::State& state) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  if (!load(static_cast<int>(state.range(0)), V, F, state)) return;
  for (auto _ : state) {
    dragd3d::PoissonSolver solver(V, F);
    benchmark::DoNotOptimize(&solver);
  }
}

// One optimisation iteration's share: solve (3 RHS) + adjoint (3 RHS), plus, timed in the same
// loop, two raw CHOLMOD solves: the floor.
void BM_PoissonIteration(benchmark::State& state) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  if (!load(static_cast<int>(state.range(0)), V, F, state)) return;
  const dragd3d::PoissonSolver solver(V, F);
  // The raw-buffer API, as the autograd function calls it (outputs preallocated once here).
  const dragd3d::JacobianStack M = solver.rest_jacobians() * 1.1;
  const Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor> dV = Eigen::MatrixXd::Random(V.rows(), 3);
  Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor> X(V.rows(), 3);
  dragd3d::JacobianStack gM(M.rows(), 3);
  const Eigen::MatrixXd b = dV;
  // One untimed round first, as in an optimisation loop that runs thousands: the first touch of
  // the output pages and of CHOLMOD's solve workspace (page faults, 40 MB of dM at 560k faces)
  // is not per-iteration work, and with 3 timed rounds at 560k it dominated the figure.
  solver.solve(M.data(), X.data());
  solver.solve_adjoint(dV.data(), X.data(), gM.data());
  benchmark::DoNotOptimize(solver.solve_raw(solver.solve_raw(b)).data());
  double t_iter = 0, t_raw = 0;
  for (auto _ : state) {
    const double t0 = wall_seconds();
    solver.solve(M.data(), X.data());
    solver.solve_adjoint(dV.data(), X.data(), gM.data());
    benchmark::DoNotOptimize(gM.data());
    const double t1 = wall_seconds();
    const Eigen::MatrixXd x1 = solver.solve_raw(b);
    const Eigen::MatrixXd x2 = solver.solve_raw(x1);
    benchmark::DoNotOptimize(x2.data());
    const double t2 = wall_seconds();
    t_iter += t1 - t0;
    t_raw += t2 - t1;
    state.SetIterationTime(t1 - t0);
  }
  const double n = static_cast<double>(state.iterations());
  state.counters["iter_ms"] = 1e3 * t_iter / n;
  state.counters["2raw_ms"] = 1e3 * t_raw / n;
  state.counters["ratio_to_2_raw"] = t_iter / t_raw;
  state.counters["threads"] = at::get_num_threads();
}

}  // namespace

BENCHMARK(BM_PoissonFactor)->Arg(3)->Arg(10)->Arg(100)->Arg(500)->Unit(benchmark::kMillisecond)->MinTime(0.5);
BENCHMARK(BM_PoissonIteration)->Arg(3)->Arg(10)->Arg(100)->Arg(500)->Unit(benchmark::kMillisecond)->UseManualTime()->MinTime(0.5);
// The OpenMP wait policy of the CLI (core/threads.h): a bounded spin at a fixed thread count.
DRAGD3D_OPENMP_BOUNDED_SPIN();

int main(int argc, char** argv) {
  at::set_num_threads(dragd3d::thread_count());  // as the CLI: DRAGD3D_THREADS or the hardware's count
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
