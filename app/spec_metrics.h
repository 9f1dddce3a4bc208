// The bridge from an edit specification to the metrics module: a resolved edit's handles,
// region and rigidity mask as MetricsOptions, so `dragd3d metrics --spec` (and any front end that
// measures a run of a spec) measures exactly what the edit was asked to do.
#pragma once

#include "dragd3d/deform/edit_spec.h"
#include "dragd3d/metrics/edit_metrics.h"

namespace dragd3d::app {

/// The metrics inputs of `resolved` (resolve_edit_spec against `input`): every handle as
/// face + barycentric + absolute target (input frame), the region's faces as the edit moves them
/// (the edge-connected parts of the region that hold a handle, extract_submesh as Edit does, so
/// the count is `dragd3d edit`'s; empty: all) and the rigid faces.
MetricsOptions metrics_options(const ResolvedEdit& resolved, const Mesh& input);

}  // namespace dragd3d::app
