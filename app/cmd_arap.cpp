// `dragd3d arap SPEC`: the ARAP baseline on the same edit specification as `dragd3d edit`
// (job/arap_job.h: the same region, its boundary fixed, each handle a CGAL control vertex). Outputs, as `dragd3d edit` writes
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
#include "dragd3d/job/arap_job.h"
#include "dragd3d/core/atomic_file.h"
#include "dragd3d/core/check.h"
#include "dragd3d/deform/edit_spec.h"
#include "dragd3d/core/log.h"
#include "dragd3d/mesh/mesh_io.h"
#include "dragd3d/mesh/validate.h"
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

int run_arap(const ArapArgs& a) {
  ArapJobOptions opt;
  opt.method = a.method;
  opt.iterations = a.iterations;
  opt.tolerance = a.tolerance;
  DRAGD3D_CHECK(a.method == "sre_arap" || a.method == "arap", "--method = \"{}\": expected sre_arap or arap", a.method);
  DRAGD3D_CHECK(a.iterations > 0, "--iterations = {} must be > 0", a.iterations);
  DRAGD3D_CHECK(std::isfinite(a.tolerance) && a.tolerance >= 0, "--tolerance must be finite and >= 0");
  EditSpec spec = parse_edit_spec(a.spec);
  if (a.o_out->count()) spec.output = fs::path(a.out).lexically_normal();
  check_output_folder(spec.output);

  const Mesh mesh = read_mesh(spec.mesh);
  for (const std::string& w : check_mesh_editable(mesh, spec.mesh.string())) log::warn("{}", w);
  check_mesh_writable(mesh, spec.output / mesh.source_path.filename());
  const ResolvedEdit resolved = resolve_edit_spec(spec, mesh);
  const ArapJobResult r = run_arap_job(mesh, resolved, spec.name, opt);
  const json& line = r.summary;

  write_arap_outputs(spec.output, mesh, spec, resolved, r);
  if (!a.quiet)
    std::printf("dragd3d arap (%s): %zu region faces, %zu control vertices, %.1f ms; max handle error %.4g "
                "(%.3g%% of the bounding-box diagonal)\nwrote %s\n",
                a.method.c_str(), r.roi_faces.size(), r.control_vertices.size(), line["ms"].get<double>(),
                line["max_handle_error"].get<double>(), line["max_handle_error_pct"].get<double>(),
                spec.output.string().c_str());
  return 0;
}

const Registrar register_arap(20, [](CLI::App& parent) {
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
