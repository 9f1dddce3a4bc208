// The summary of a batch, from the runs' markers alone (so a Slurm collect job, a local batch and
// `dragd3d batch --collect` write the same thing): summary.json (every run: case, method,
// status, error, output, seconds, metrics), summary.csv (one line per run, the headline
// metrics) and summary.html, self-contained: one row per case, one column group per method with
// the before/after thumbnail, the metrics, time, status and a link to the run's report.html;
// columns sort on click; failed and unfinished runs are listed first with their one-line error.
#pragma once

#include <nlohmann/json.hpp>

#include "batch_manifest.h"
#include "batch_run.h"

namespace dragd3d::app {

/// summary.json's content; its "runs" list those that are not done first (failed, incomplete,
/// pending), each group in run order. A run without a marker is "incomplete" (started, then
/// killed or still running) or "pending" (never started).
nlohmann::json collect_batch_summary(const BatchManifest& manifest, const BatchOptions& options);

/// summary.csv's text.
std::string batch_summary_csv(const nlohmann::json& summary);

/// summary.html's text (thumbnails embedded as data URIs, read from options.out).
std::string batch_summary_html(const nlohmann::json& summary, const BatchOptions& options);

/// Writes the three files into options.out (each atomically) and returns the summary.
nlohmann::json write_batch_summary(const BatchManifest& manifest, const BatchOptions& options);

}  // namespace dragd3d::app
