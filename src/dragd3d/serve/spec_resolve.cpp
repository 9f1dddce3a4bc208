#include "dragd3d/serve/spec_resolve.h"

namespace dragd3d::serve {

using nlohmann::json;

json resolved_edit_json(const EditSpec& spec, const ResolvedEdit& r) {
  json handles = json::array();
  json final_targets = json::array();
  for (size_t k = 0; k < r.settings.handles.size(); ++k) {
    const SurfaceHandle& h = r.settings.handles[k];
    const Eigen::Vector3d& q = r.handle_points[k];
    handles.push_back({{"face", h.face},
                       {"barycentric", {h.barycentric[0], h.barycentric[1], h.barycentric[2]}},
                       {"target", {h.target[0], h.target[1], h.target[2]}},
                       {"point", {q[0], q[1], q[2]}}});
    Eigen::Vector3d t = h.target;
    if (!spec.target_schedule.empty() && k < spec.target_schedule.back().targets.size())
      t = spec.target_schedule.back().targets[k];
    final_targets.push_back({t[0], t[1], t[2]});
  }
  return json{{"handles", handles},
              {"region_faces", r.settings.region_faces.empty() ? json("all") : json(r.settings.region_faces)},
              {"rigid_faces", r.settings.rigid_faces},
              {"final_targets", final_targets},
              {"iterations", spec.iterations},
              {"lr_decay", spec.lr_decay}};
}

}  // namespace dragd3d::serve
