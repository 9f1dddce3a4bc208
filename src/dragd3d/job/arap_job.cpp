#include "dragd3d/job/arap_job.h"

#include <algorithm>
#include <chrono>
#include <cmath>

#include "dragd3d/core/atomic_file.h"
#include "dragd3d/core/check.h"
#include "dragd3d/mesh/mesh_io.h"
#include "dragd3d/mesh/normals.h"
#include "dragd3d/mesh/topology.h"

namespace dragd3d {

using nlohmann::json;

namespace {

Eigen::Vector3d surface_point(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F, const SurfaceHandle& h) {
  Eigen::Vector3d p = Eigen::Vector3d::Zero();
  for (int k = 0; k < 3; ++k) p += h.barycentric[k] * V.row(F(h.face, k)).transpose();
  return p;
}


}  // namespace

ArapJobResult run_arap_job(const Mesh& mesh, const ResolvedEdit& resolved, const std::string& spec_name,
                           const ArapJobOptions& options) {
  DRAGD3D_CHECK(options.method == "sre_arap" || options.method == "arap", "{}: ARAP method \"{}\": expected sre_arap or arap",
                spec_name, options.method);
  DRAGD3D_CHECK(options.iterations > 0, "{}: ARAP iterations = {} must be > 0", spec_name, options.iterations);
  DRAGD3D_CHECK(std::isfinite(options.tolerance) && options.tolerance >= 0,
                "{}: ARAP tolerance must be finite and >= 0", spec_name);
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
    DRAGD3D_CHECK(it != region.end() && *it == h.face, "{}: a handle's face {} is outside the region", spec_name, h.face);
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
                    spec_name, j, k, best);
    controls.push_back(best);
    targets.row(static_cast<Eigen::Index>(k)) = mesh.V.row(best) + (h.target - p).transpose();
  }

  ArapOptions opt;
  opt.mode = options.method == "arap" ? ArapMode::Arap : ArapMode::SreArap;
  opt.iterations = options.iterations;
  opt.tolerance = options.tolerance;
  const auto t0 = std::chrono::steady_clock::now();
  const Eigen::MatrixXd V = arap_deform(mesh, roi, controls, targets, opt);
  const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();

  double max_err = 0, max_ctrl = 0;
  for (size_t k = 0; k < s.handles.size(); ++k) {
    max_err = std::max(max_err, (surface_point(V, mesh.F, s.handles[k]) - s.handles[k].target).norm());
    max_ctrl = std::max(max_ctrl, (V.row(controls[k]) - targets.row(static_cast<Eigen::Index>(k))).norm());
  }
  const double diag = bounding_box_diagonal(mesh.V);
  ArapJobResult result;
  result.summary = json{{"method", options.method},
                  {"arap_iterations", options.iterations},
                  {"tolerance", options.tolerance},
                  {"roi_faces", roi.size()},
                  {"control_vertices", controls},
                  {"max_handle_error", max_err},
                  {"max_handle_error_pct", diag > 0 ? 100.0 * max_err / diag : 0.0},
                  {"max_control_error", max_ctrl},
                  {"ms", ms},
                  {"final", true},
                  {"partial", false}};
  result.vertices = V;
  result.roi_faces = std::move(roi);
  result.control_vertices = std::move(controls);
  return result;
}

std::filesystem::path write_arap_outputs(const std::filesystem::path& out_dir, const Mesh& mesh, const EditSpec& spec,
                                         const ResolvedEdit& resolved, const ArapJobResult& result) {
  std::error_code ec;
  std::filesystem::create_directories(out_dir, ec);
  DRAGD3D_CHECK_AS(IoError, !ec, "output = {}: cannot create the folder ({})", out_dir.string(), ec.message());
  const Mesh out_mesh = with_positions(mesh, result.vertices);  // normals recomputed
  const std::filesystem::path path = out_dir / mesh.source_path.filename();
  write_mesh(out_mesh, path);
  write_text_atomic(out_dir / "spec.resolved.json", resolved_spec_json(spec, resolved).dump(1) + "\n");
  write_text_atomic(out_dir / "log.jsonl", result.summary.dump() + "\n");
  return path;
}

}  // namespace dragd3d
