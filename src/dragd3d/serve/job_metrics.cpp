#include "dragd3d/serve/job_metrics.h"

#include "dragd3d/core/check.h"
#include "dragd3d/metrics/edit_metrics.h"

namespace dragd3d::serve {

nlohmann::json job_metrics_json(const ServerJob& job, bool self_intersections) {
  const JobSnapshot s = job.snapshot();
  DRAGD3D_CHECK(s.status != "loading", "job {} has not started: ask for its metrics once it runs", job.id());
  const Mesh& rest = job.mesh();
  const Eigen::MatrixXd V = job.vertices();
  DRAGD3D_CHECK(rest.num_vertices() > 0 && V.rows() == rest.num_vertices(), "job {} has no result to measure", job.id());
  const ResolvedEdit r = resolve_edit_spec(job.spec(), rest);
  const std::vector<Eigen::Vector3d> targets = job.targets();
  MetricsOptions opt;
  opt.region_faces = r.settings.region_faces;
  opt.rigid_faces = r.settings.rigid_faces;
  opt.self_intersections = self_intersections;
  for (size_t k = 0; k < r.settings.handles.size(); ++k) {
    const SurfaceHandle& h = r.settings.handles[k];
    MetricsHandle mh;
    mh.face = h.face;
    mh.barycentric = h.barycentric;
    mh.target = k < targets.size() ? targets[k] : h.target;
    opt.handles.push_back(mh);
  }
  nlohmann::json j = compute_edit_metrics(rest.V, rest.F, V, rest.F, opt).to_json();
  j["id"] = job.id();
  j["method"] = job.method();
  j["iteration"] = s.iteration;
  return j;
}

}  // namespace dragd3d::serve
