#include "spec_metrics.h"

#include <numeric>

#include "dragd3d/geometry/submesh.h"

namespace dragd3d::app {

MetricsOptions metrics_options(const ResolvedEdit& resolved, const Mesh& input) {
  MetricsOptions opt;
  // The region as the edit moves it (Edit's own extraction): the parts that hold a handle.
  std::vector<int> region = resolved.settings.region_faces, handle_faces;
  if (region.empty()) {
    region.resize(static_cast<size_t>(input.num_faces()));
    std::iota(region.begin(), region.end(), 0);
  }
  for (const SurfaceHandle& h : resolved.settings.handles) handle_faces.push_back(h.face);
  const SubMesh roi = extract_submesh(input.V, input.F, region, handle_faces);
  opt.region_faces.assign(roi.face_to_full.data(), roi.face_to_full.data() + roi.face_to_full.size());
  if (static_cast<int>(opt.region_faces.size()) == input.num_faces()) opt.region_faces.clear();  // all: as before
  opt.rigid_faces = resolved.settings.rigid_faces;
  for (const SurfaceHandle& h : resolved.settings.handles) {
    MetricsHandle mh;
    mh.face = h.face;
    mh.barycentric = h.barycentric;
    mh.target = h.target;
    opt.handles.push_back(mh);
  }
  return opt;
}

}  // namespace dragd3d::app
