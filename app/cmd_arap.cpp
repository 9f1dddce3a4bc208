// `dragd3d arap SPEC`: the ARAP baseline on the same edit specification as `dragd3d edit`: the
// same region (the components of it that hold a handle), its boundary fixed, each handle as a
// CGAL control vertex. A surface-point handle (face + barycentric, or a screen pick) uses the
// corner of its face nearest to the point, displaced by the handle's displacement (target −
// point), so a vertex handle reaches its target exactly. Outputs, as `dragd3d edit` writes
// them: the deformed mesh in the input's format and vertex order, spec.resolved.json, and
// log.jsonl (one line: method, handle errors, time). The spec's `iterations` belong to the
// DragD3D optimiser; ARAP's own iteration count is --iterations (default 50).
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "command.h"
#include "dragd3d/baseline/arap.h"
#include "dragd3d/core/atomic_file.h"
#include "dragd3d/core/check.h"
#include "dragd3d/deform/edit_spec.h"
#include "dragd3d/mesh/mesh_io.h"
#include "dragd3d/mesh/topology.h"

namespace dragd3d::app {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

struct ArapArgs {
  std::string spec, out, method = "sre_arap";
  int iterations = 50;
  double tolerance = 1e-6;
  bool quiet = false;
  CLI::Option* o_out = nullptr;
};

Eigen::Vector3d surface_point(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F, const SurfaceHandle& h) {
  Eigen::Vector3d p = Eigen::Vector3d::Zero();
  for (int k = 0; k < 3; ++k) p += h.barycentric[k] * V.row(F(h.face, k)).transpose();
  return p;
}

int run_arap(const ArapArgs& a) {
  DRAGD3D_CHECK(a.method == "sre_arap" || a.method == "arap", "--method = \"{}\": expected sre_arap or arap", a.method);
  DRAGD3D_CHECK(a.iterations > 0, "--iterations = {} must be > 0", a.iterations);
  DRAGD3D_CHECK(std::isfinite(a.tolerance) && a.tolerance >= 0, "--tolerance must be finite and >= 0");
  EditSpec spec = parse_edit_spec(a.spec);
  if (a.o_out->count()) spec.output = fs::path(a.out).lexically_normal();
  check_output_folder(spec.output);

  const Mesh mesh = read_mesh(spec.mesh);
  const ResolvedEdit resolved = resolve_edit_spec(spec, mesh);
  const EditSettings& s = resolved.settings;

  // The region, reduced (as Edit does) to its edge-connected components that hold a handle.
  std::vector<int> region = s.region_faces;
  std::sort(region.begin(), region.end());
  region.erase(std::unique(region.begin(), region.end()), region.end());
  if (region.empty()) {
    region.resize(static_cast<size_t>(mesh.num_faces()));
    for (int f = 0; f < mesh.num_faces(); ++f) region[static_cast<size_t>(f)] = f;
  }
  Eigen::MatrixXi RF(static_cast<Eigen::Index>(region.size()), 3);
  for (size_t i = 0; i < region.size(); ++i) RF.row(static_cast<Eigen::Index>(i)) = mesh.F.row(region[i]);
  int ncomp = 0;
  const Eigen::VectorXi comp = connected_components(RF, &ncomp);
  std::vector<char> keep(static_cast<size_t>(ncomp), 0);
  for (const SurfaceHandle& h : s.handles) {
    const auto it = std::lower_bound(region.begin(), region.end(), h.face);
    DRAGD3D_CHECK(it != region.end() && *it == h.face, "{}: a handle's face {} is outside the region", spec.name, h.face);
    keep[static_cast<size_t>(comp[it - region.begin()])] = 1;
  }
  std::vector<int> roi;
  for (size_t i = 0; i < region.size(); ++i)
    if (keep[static_cast<size_t>(comp[static_cast<Eigen::Index>(i)])]) roi.push_back(region[i]);

  std::vector<int> controls;
  Eigen::MatrixXd targets(static_cast<Eigen::Index>(s.handles.size()), 3);
  for (size_t k = 0; k < s.handles.size(); ++k) {
    const SurfaceHandle& h = s.handles[k];
    const Eigen::Vector3d p = surface_point(mesh.V, mesh.F, h);
    int best = mesh.F(h.face, 0);
    for (int c = 1; c < 3; ++c)
      if ((mesh.V.row(mesh.F(h.face, c)).transpose() - p).norm() < (mesh.V.row(best).transpose() - p).norm())
        best = mesh.F(h.face, c);
    for (size_t j = 0; j < controls.size(); ++j)
      DRAGD3D_CHECK(controls[j] != best, "{}: handles[{}] and handles[{}] both use vertex {} as their ARAP control",
                    spec.name, j, k, best);
    controls.push_back(best);
    targets.row(static_cast<Eigen::Index>(k)) = mesh.V.row(best) + (h.target - p).transpose();
  }

  ArapOptions opt;
  opt.mode = a.method == "arap" ? ArapMode::Arap : ArapMode::SreArap;
  opt.iterations = a.iterations;
  opt.tolerance = a.tolerance;
  const auto t0 = std::chrono::steady_clock::now();
  const Eigen::MatrixXd V = arap_deform(mesh, roi, controls, targets, opt);
  const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();

  double max_err = 0, max_ctrl = 0;
  for (size_t k = 0; k < s.handles.size(); ++k) {
    max_err = std::max(max_err, (surface_point(V, mesh.F, s.handles[k]) - s.handles[k].target).norm());
    max_ctrl = std::max(max_ctrl, (V.row(controls[k]) - targets.row(static_cast<Eigen::Index>(k))).norm());
  }
  const double diag = bounding_box_diagonal(mesh.V);
  const json line{{"method", a.method},
                  {"arap_iterations", a.iterations},
                  {"tolerance", a.tolerance},
                  {"roi_faces", roi.size()},
                  {"control_vertices", controls},
                  {"max_handle_error", max_err},
                  {"max_handle_error_pct", diag > 0 ? 100.0 * max_err / diag : 0.0},
                  {"max_control_error", max_ctrl},
                  {"ms", ms},
                  {"final", true},
                  {"partial", false}};

  std::error_code ec;
  fs::create_directories(spec.output, ec);
  DRAGD3D_CHECK_AS(IoError, !ec, "output = {}: cannot create the folder ({})", spec.output.string(), ec.message());
  Mesh out_mesh = mesh;
  out_mesh.V = V;
  write_mesh(out_mesh, spec.output / mesh.source_path.filename());
  write_text_atomic(spec.output / "spec.resolved.json", resolved_spec_json(spec, resolved).dump(1) + "\n");
  write_text_atomic(spec.output / "log.jsonl", line.dump() + "\n");
  if (!a.quiet)
    std::printf("dragd3d arap (%s): %zu region faces, %zu control vertices, %.1f ms; max handle error %.4g "
                "(%.3g%% of the bounding-box diagonal)\nwrote %s\n",
                a.method.c_str(), roi.size(), controls.size(), ms, max_err, diag > 0 ? 100.0 * max_err / diag : 0.0,
                spec.output.string().c_str());
  return 0;
}

const Registrar registrar(20, [](CLI::App& parent) {
  auto args = std::make_shared<ArapArgs>();
  CLI::App* sub = parent.add_subcommand(
      "arap", "The ARAP baseline (CGAL Surface_mesh_deformation) on an edit specification's region and handles");
  sub->add_option("spec", args->spec, "The edit specification (JSON, as for `dragd3d edit`)")->required();
  args->o_out = sub->add_option("--out", args->out, "Output folder (default: the spec's output)");
  sub->add_option("--method", args->method, "sre_arap | arap (default sre_arap)");
  sub->add_option("--iterations", args->iterations, "ARAP local/global iterations at most (default 50)");
  sub->add_option("--tolerance", args->tolerance, "Stop at this relative energy change (default 1e-6)");
  sub->add_flag("-q,--quiet", args->quiet, "No progress output (errors only)");
  return std::pair<CLI::App*, Action>{sub, [args] { return run_arap(*args); }};
});

}  // namespace
}  // namespace dragd3d::app
