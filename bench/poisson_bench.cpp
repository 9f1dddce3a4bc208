// Poisson solve benchmarks (issue: foundation). For ~3k, ~10k, ~100k and ~500k faces: the
// factorisation, one iteration (forward + adjoint, 3 right-hand sides each), and two raw CHOLMOD
// solves as the baseline the iteration is compared against (counter "ratio_to_2_raw").
//   build/bench/poisson_bench --benchmark_counters_tabular=true
#include <benchmark/benchmark.h>

#include <chrono>
#include <filesystem>
#include <map>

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
  const dragd3d::JacobianStack M = solver.rest_jacobians() * 1.1;
  const Eigen::MatrixXd dV = Eigen::MatrixXd::Random(V.rows(), 3);
  double t_iter = 0, t_raw = 0;
  using clock = std::chrono::steady_clock;
  for (auto _ : state) {
    auto t0 = clock::now();
    const Eigen::MatrixXd X = solver.solve(M);
    const dragd3d::JacobianStack gM = solver.solve_adjoint(dV, X);
    benchmark::DoNotOptimize(gM.data());
    auto t1 = clock::now();
    const Eigen::MatrixXd a = solver.solve_raw(dV);
    const Eigen::MatrixXd b = solver.solve_raw(a);
    benchmark::DoNotOptimize(b.data());
    auto t2 = clock::now();
    t_iter += std::chrono::duration<double>(t1 - t0).count();
    t_raw += std::chrono::duration<double>(t2 - t1).count();
    state.SetIterationTime(std::chrono::duration<double>(t1 - t0).count());
  }
  const double n = static_cast<double>(state.iterations());
  state.counters["iter_ms"] = 1e3 * t_iter / n;
  state.counters["2raw_ms"] = 1e3 * t_raw / n;
  state.counters["ratio_to_2_raw"] = t_iter / t_raw;
}

}  // namespace

BENCHMARK(BM_PoissonFactor)->Arg(3)->Arg(10)->Arg(100)->Arg(500)->Unit(benchmark::kMillisecond)->MinTime(0.5);
BENCHMARK(BM_PoissonIteration)->Arg(3)->Arg(10)->Arg(100)->Arg(500)->Unit(benchmark::kMillisecond)->UseManualTime()->MinTime(0.5);
BENCHMARK_MAIN();
