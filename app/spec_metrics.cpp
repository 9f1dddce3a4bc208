#include "spec_metrics.h"

namespace dragd3d::app {

MetricsOptions metrics_options(const ResolvedEdit& resolved) {
  MetricsOptions opt;
  opt.region_faces = resolved.settings.region_faces;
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
