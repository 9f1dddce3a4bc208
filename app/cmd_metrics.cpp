// `dragd3d metrics INPUT RESULT [--spec SPEC] [--json]`: the quality metrics of a result mesh
// against its input (docs/metrics.md): handle error, flipped faces, distortion over the region,
// rigid faces' deviation from an isometry, self-intersections created, volume change, and the
// largest displacement outside the region. With --spec, the handles, region and rigidity mask
// are the edit specification's, resolved against INPUT exactly as `dragd3d edit` resolves them
// (the spec's own `mesh` is only checked to exist); without it the whole mesh is the region and
// there are no handles or rigid faces. Prints a table, or the metrics as JSON with --json.
// Exit code 0 whatever the numbers say; 1 with a one-line error for unreadable or mismatched
// meshes and bad specifications.
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "command.h"
#include "dragd3d/core/check.h"
#include "dragd3d/deform/edit_spec.h"
#include "dragd3d/mesh/mesh_io.h"
#include "dragd3d/mesh/validate.h"
#include "dragd3d/metrics/edit_metrics.h"
#include "spec_metrics.h"

namespace dragd3d::app {
namespace {

namespace fs = std::filesystem;

struct MetricsArgs {
  std::string input, result, spec;
  bool json = false;
  bool no_self_intersections = false;
};

std::string fmt_opt(const std::optional<double>& v, const char* format = "%.4g") {
  if (!v || !std::isfinite(*v)) return v ? "inf" : "n/a";
  char buf[64];
  std::snprintf(buf, sizeof buf, format, *v);
  return buf;
}

std::string fmt_num(double v) { return fmt_opt(std::optional<double>(v)); }

void print_table(const MetricsArgs& a, const EditMetrics& m) {
  std::printf("dragd3d metrics: %s against %s\n", a.result.c_str(), a.input.c_str());
  std::printf("  mesh                  %d vertices, %d faces; region %d faces, %d rigid; diagonal %s\n", m.num_vertices,
              m.num_faces, m.region_faces, m.rigid_faces, fmt_num(m.diagonal).c_str());
  if (m.handles > 0)
    std::printf("  handle error          max %s (%s%% of the diagonal), mean %s (%s%%) over %d handles\n",
                fmt_opt(m.max_handle_error).c_str(), fmt_opt(m.max_handle_error_pct, "%.3g").c_str(),
                fmt_opt(m.mean_handle_error).c_str(), fmt_opt(m.mean_handle_error_pct, "%.3g").c_str(), m.handles);
  else
    std::printf("  handle error          n/a (no handles: pass --spec)\n");
  std::printf("  flipped faces         %d", m.flipped_faces);
  if (!m.flipped.empty()) std::printf(" (first: %d)", m.flipped.front());
  std::printf("\n");
  std::printf("  sigma1 / sigma2       mean %s / %s, p95 %s / %s\n", fmt_num(m.sigma_max.mean).c_str(),
              fmt_num(m.sigma_min.mean).c_str(), fmt_num(m.sigma_max.p95).c_str(), fmt_num(m.sigma_min.p95).c_str());
  std::printf("  area distortion       mean %s, p95 %s   |s1*s2 - 1|\n", fmt_num(m.area_distortion.mean).c_str(),
              fmt_num(m.area_distortion.p95).c_str());
  std::printf("  conformal distortion  mean %s, p95 %s   s1/s2\n", fmt_num(m.conformal_distortion.mean).c_str(),
              fmt_num(m.conformal_distortion.p95).c_str());
  if (m.degenerate_faces > 0) std::printf("  degenerate faces      %d region faces of zero area (not measured)\n", m.degenerate_faces);
  if (m.rigid_max_isometry_deviation)
    std::printf("  rigid faces           max |J^T J - I|_F %s (face %d)\n", fmt_opt(m.rigid_max_isometry_deviation).c_str(),
                m.rigid_worst_face);
  else
    std::printf("  rigid faces           n/a (no rigidity mask)\n");
  if (m.self_intersections_created)
    std::printf("  self-intersections    before %d, after %d, created %d (face pairs)\n", *m.self_intersections_before,
                *m.self_intersections_after, *m.self_intersections_created);
  else
    std::printf("  self-intersections    n/a (%s)\n", m.self_intersections_skipped.c_str());
  if (m.volume_change)
    std::printf("  volume change         %+.4g%% (%s -> %s)\n", 100.0 * *m.volume_change, fmt_opt(m.volume_before).c_str(),
                fmt_opt(m.volume_after).c_str());
  else
    std::printf("  volume change         n/a (%s)\n", m.closed ? "zero input volume" : "the mesh is not closed");
  if (m.outside_vertices > 0) {
    std::printf("  outside the region    max displacement %s", fmt_num(m.max_outside_displacement).c_str());
    if (m.max_outside_vertex >= 0) std::printf(" (vertex %d)", m.max_outside_vertex);
    std::printf("; %d of %d vertices moved\n", m.outside_moved, m.outside_vertices);
  } else {
    std::printf("  outside the region    n/a (the region is the whole mesh)\n");
  }
}

int run_metrics(const MetricsArgs& a) {
  const Mesh input = read_mesh(a.input);
  const Mesh result = read_mesh(a.result);
  DRAGD3D_CHECK(result.num_vertices() == input.num_vertices(),
                "{}: {} vertices, but the input {} has {}: a result must keep its input's vertices", a.result,
                result.num_vertices(), a.input, input.num_vertices());
  DRAGD3D_CHECK(result.num_faces() == input.num_faces(),
                "{}: {} faces, but the input {} has {}: a result must keep its input's faces", a.result,
                result.num_faces(), a.input, input.num_faces());

  check_finite_coordinates(input, a.input);
  check_finite_coordinates(result, a.result);
  MetricsOptions opt;
  if (!a.spec.empty()) {
    const EditSpec spec = parse_edit_spec(a.spec);
    // The spec must be about INPUT: the same file, or a copy with the same vertices and faces
    // (an output folder's input/ copy); measuring another mesh's handles means nothing.
    std::error_code ec;
    if (!fs::equivalent(spec.mesh, a.input, ec)) {
      const Mesh spec_mesh = read_mesh(spec.mesh);
      DRAGD3D_CHECK(spec_mesh.num_vertices() == input.num_vertices() && spec_mesh.num_faces() == input.num_faces(),
                    "--spec {}: its mesh {} has {} vertices and {} faces, but INPUT {} has {} and {}: the spec is "
                    "for another mesh",
                    a.spec, spec.mesh.string(), spec_mesh.num_vertices(), spec_mesh.num_faces(), a.input,
                    input.num_vertices(), input.num_faces());
      DRAGD3D_CHECK(spec_mesh.V == input.V && spec_mesh.F == input.F,
                    "--spec {}: its mesh {} has the vertex and face counts of INPUT {} but other positions or "
                    "faces: the spec is for another mesh",
                    a.spec, spec.mesh.string(), a.input);
    }
    opt = metrics_options(resolve_edit_spec(spec, input), input);
  }
  opt.self_intersections = !a.no_self_intersections;
  const EditMetrics m = compute_edit_metrics(input.V, input.F, result.V, result.F, opt);
  if (a.json) {
    nlohmann::json j = m.to_json();
    j["input"] = a.input;
    j["result"] = a.result;
    j["spec"] = a.spec.empty() ? nlohmann::json(nullptr) : nlohmann::json(a.spec);
    std::printf("%s\n", j.dump(2).c_str());
  } else {
    print_table(a, m);
  }
  return 0;
}

const Registrar register_metrics(30, [](CLI::App& parent) {
  auto args = std::make_shared<MetricsArgs>();
  CLI::App* sub = parent.add_subcommand("metrics", "Quality metrics of a result mesh against its input (docs/metrics.md)");
  sub->add_option("INPUT", args->input, "The input mesh (.obj, .ply, .off, .gltf, .glb)")->required();
  sub->add_option("RESULT", args->result, "The result mesh: the input's vertices and faces, moved")->required();
  sub->add_option("--spec", args->spec,
                  "Edit specification whose handles, region and rigidity mask to measure (resolved against INPUT; "
                  "default: none, the whole mesh is the region)");
  sub->add_flag("--json", args->json, "Print the metrics as JSON on stdout");
  sub->add_flag("--no-self-intersections", args->no_self_intersections,
                "Skip the CGAL self-intersection test (the slowest metric on large meshes)");
  return std::pair<CLI::App*, Action>{sub, [args] { return run_metrics(*args); }};
});

}  // namespace
}  // namespace dragd3d::app
