// The CGAL ARAP baseline on the chair edit (../shared/cases/chair/edit.json): one complete
// arap_deform (CGAL mesh build, factorisation, local/global iterations) for SR-ARAP and ARAP,
// each timed in the same loop as one Poisson forward solve (3 right-hand sides) of the whole
// chair with the prefactored PoissonSolver: counter "ratio_to_poisson_solve".
//   build/bench/arap_bench --benchmark_counters_tabular=true
#include <benchmark/benchmark.h>

#include <time.h>

#include <filesystem>

#include "dragd3d/baseline/arap.h"
#include "dragd3d/deform/edit_spec.h"
#include "dragd3d/geometry/poisson.h"
#include "dragd3d/mesh/mesh_io.h"

namespace {

namespace fs = std::filesystem;

// This thread's CPU time (the machine is shared; wall time measures the neighbours).
double thread_seconds() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

void BM_ArapChair(benchmark::State& state) {
  const fs::path spec_path = fs::path(DRAGD3D_SHARED_DIR) / "cases/chair/edit.json";
  if (!fs::exists(spec_path)) {
    state.SkipWithError(("chair case not found: " + spec_path.string()).c_str());
    return;
  }
  const dragd3d::EditSpec spec = dragd3d::parse_edit_spec(spec_path);
  const dragd3d::Mesh mesh = dragd3d::read_mesh(spec.mesh);
  const dragd3d::ResolvedEdit resolved = dragd3d::resolve_edit_spec(spec, mesh);
  // Each handle's nearest corner as the control vertex, displaced like the handle (as cmd_arap).
  std::vector<int> controls;
  Eigen::MatrixXd targets(static_cast<Eigen::Index>(resolved.settings.handles.size()), 3);
  for (size_t k = 0; k < resolved.settings.handles.size(); ++k) {
    const auto& h = resolved.settings.handles[k];
    Eigen::Vector3d p = Eigen::Vector3d::Zero();
    for (int c = 0; c < 3; ++c) p += h.barycentric[c] * mesh.V.row(mesh.F(h.face, c)).transpose();
    int best = mesh.F(h.face, 0);
    for (int c = 1; c < 3; ++c)
      if ((mesh.V.row(mesh.F(h.face, c)).transpose() - p).norm() < (mesh.V.row(best).transpose() - p).norm())
        best = mesh.F(h.face, c);
    controls.push_back(best);
    targets.row(static_cast<Eigen::Index>(k)) = mesh.V.row(best) + (h.target - p).transpose();
  }
  dragd3d::ArapOptions opt;
  opt.mode = state.range(0) == 0 ? dragd3d::ArapMode::SreArap : dragd3d::ArapMode::Arap;
  const dragd3d::PoissonSolver solver(mesh.V, mesh.F);
  const dragd3d::JacobianStack M = solver.rest_jacobians() * 1.1;
  double t_arap = 0, t_solve = 0;
  for (auto _ : state) {
    const double t0 = thread_seconds();
    const Eigen::MatrixXd V = dragd3d::arap_deform(mesh, resolved.settings.region_faces, controls, targets, opt);
    benchmark::DoNotOptimize(V.data());
    const double t1 = thread_seconds();
    const Eigen::MatrixXd X = solver.solve(M);
    benchmark::DoNotOptimize(X.data());
    const double t2 = thread_seconds();
    t_arap += t1 - t0;
    t_solve += t2 - t1;
    state.SetIterationTime(t1 - t0);
  }
  state.counters["roi_faces"] = static_cast<double>(resolved.settings.region_faces.size());
  state.counters["arap_ms"] = 1e3 * t_arap / static_cast<double>(state.iterations());
  state.counters["poisson_solve_ms"] = 1e3 * t_solve / static_cast<double>(state.iterations());
  state.counters["ratio_to_poisson_solve"] = t_arap / t_solve;
}
BENCHMARK(BM_ArapChair)->Arg(0)->Arg(1)->ArgName("mode(0=SR-ARAP,1=ARAP)")->UseManualTime()->Unit(benchmark::kMillisecond)->MinTime(2.0);

}  // namespace

BENCHMARK_MAIN();
