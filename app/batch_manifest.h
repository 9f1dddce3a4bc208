// The manifest of `dragd3d batch` (schema/batch_manifest.schema.json): cases (an edit
// specification plus overrides) × methods (dragd3d with spec overrides, or the ARAP baseline),
// expanded into numbered runs. Run i is case i / M, method i % M (M methods), the index a Slurm
// array task receives. Paths are relative to the manifest's folder.
#pragma once

#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "dragd3d/job/arap_job.h"

namespace dragd3d::app {

struct BatchCase {
  std::string name;              ///< folder name under the output folder
  std::filesystem::path spec;    ///< resolved against the manifest's folder
  nlohmann::json overrides = nlohmann::json::object();
};

struct BatchMethod {
  std::string name;              ///< folder name under the case's folder
  bool arap = false;             ///< the ARAP baseline instead of a DragD3D edit
  nlohmann::json overrides = nlohmann::json::object();  ///< dragd3d: merged into the spec after the case's
  ArapJobOptions arap_options;   ///< arap: CGAL's method, iterations, tolerance
};

struct BatchRun {
  int index = 0;
  const BatchCase* case_ = nullptr;
  const BatchMethod* method = nullptr;
  /// Output folder relative to the batch's: <case>/<method>.
  std::filesystem::path folder() const { return std::filesystem::path(case_->name) / method->name; }
};

struct BatchManifest {
  std::filesystem::path path;    ///< the file (absolute)
  nlohmann::json overrides = nlohmann::json::object();  ///< merged into every case's spec first
  std::vector<BatchCase> cases;
  std::vector<BatchMethod> methods;
  int num_runs() const { return static_cast<int>(cases.size() * methods.size()); }
  BatchRun run(int index) const;
};

/// Reads and checks a manifest. \throw IoError when unreadable; \throw InvalidInput naming the
/// file and the field (unknown key, a name that is not a plain folder name or used twice, no
/// cases, no methods, a method that is neither "dragd3d", "arap" nor an object with a name).
/// Case specs are not read here: a bad spec fails its own runs, not the batch.
BatchManifest read_batch_manifest(const std::filesystem::path& path);

/// The paper's ablation grid (§4 "Ablation Studies") for one specification, as a manifest whose
/// spec path is relative to `manifest_dir`: the full method, w/o Jacobian (vertex displacements),
/// fixed views, SDS instead of DDS, w/o texture, w/o regulariser, w/o prior (geometry-only), and
/// the ARAP baseline.
nlohmann::json ablation_manifest(const std::filesystem::path& spec, const std::filesystem::path& manifest_dir);

}  // namespace dragd3d::app
