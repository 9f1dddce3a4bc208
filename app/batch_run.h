// One run of a batch (a case × a method) and its completion marker: the run writes into
// OUT/<case>/<method>/ exactly what `dragd3d edit` or `dragd3d arap` write, plus metrics.json
// and thumbnail.png, and last, atomically, run.json (status, error, time, metrics). A run with
// run.json "done" is never redone; a killed run (no run.json) is; a failed run is redone when
// its inputs changed since (the spec file, the overrides, the mesh file), else only with
// --retry-failed. Runs of one batch write only into their own folders, so Slurm array tasks can
// run them concurrently on a shared file system.
#pragma once

#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

#include "batch_manifest.h"

namespace dragd3d::app {

struct BatchOptions {
  std::filesystem::path out;  ///< the batch's output folder (absolute)
  /// Spec keys applied last to every dragd3d run (`--prior`, `--iterations`, `--device`).
  nlohmann::json forced = nlohmann::json::object();
  bool force = false;         ///< redo every run
  bool retry_failed = false;  ///< redo failed runs even when their inputs are unchanged
};

/// What a run needs now.
enum class RunNeed {
  Skip,          ///< done
  SkipFailed,    ///< failed, inputs unchanged since (redo with --retry-failed)
  Run,           ///< never started, killed, failed with changed inputs, or forced
};

/// OUT/<case>/<method>/run.json, or null when absent or unreadable.
nlohmann::json read_run_marker(const BatchOptions& options, const BatchRun& run);

/// A hash of everything a run's result depends on that the user may change between calls.
std::string run_fingerprint(const BatchManifest& manifest, const BatchRun& run, const BatchOptions& options);

RunNeed run_need(const BatchManifest& manifest, const BatchRun& run, const BatchOptions& options);

/// True when the run's merged specification asks for a diffusion prior (a GPU's work); false
/// for ARAP, prior "none", or a spec that does not load (it fails fast).
bool run_uses_prior(const BatchManifest& manifest, const BatchRun& run, const BatchOptions& options);

/// Runs it in this process (whatever run_need says) and returns the marker it wrote. Errors of
/// the run are caught and recorded (status "failed", the one-line message); only an unwritable
/// output folder throws.
nlohmann::json execute_run(const BatchManifest& manifest, const BatchRun& run, const BatchOptions& options);

}  // namespace dragd3d::app
