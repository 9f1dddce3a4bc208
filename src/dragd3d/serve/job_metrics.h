// The quality metrics of a job's result for the page (GET /api/jobs/ID/metrics, issue 29 points
// 2 and 13): the metrics module's handle error, flipped faces and self-intersections of the
// job's current (or final) vertices against its rest mesh, with the job's latest targets.
#pragma once

#include <nlohmann/json.hpp>

#include "dragd3d/serve/jobs.h"

namespace dragd3d::serve {

/// EditMetrics::to_json() of the job's vertices against its rest mesh: its handles (resolved
/// from its spec) with the targets it has now, its region and rigidity mask. `self_intersections`
/// false skips the CGAL test. \throw InvalidInput when the job has not started.
nlohmann::json job_metrics_json(const ServerJob& job, bool self_intersections);

}  // namespace dragd3d::serve
