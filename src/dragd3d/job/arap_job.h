// The ARAP baseline run on an edit specification (what `dragd3d arap`, the editor's comparison
// and `dragd3d batch` share): the same region (the components of it that hold a handle), its
// boundary fixed, each handle as a CGAL control vertex. A surface-point handle (face +
// barycentric, or a screen pick) uses the corner of its face nearest to the point, displaced by
// the handle's displacement (target − point), so a vertex handle reaches its target exactly.
#pragma once

#include <Eigen/Core>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "dragd3d/baseline/arap.h"
#include "dragd3d/deform/edit_spec.h"
#include "dragd3d/mesh/mesh.h"

namespace dragd3d {

struct ArapJobOptions {
  std::string method = "sre_arap";  ///< "sre_arap" or "arap"
  int iterations = 50;              ///< ARAP's local/global iterations at most
  double tolerance = 1e-6;          ///< relative energy change to stop at
};

struct ArapJobResult {
  Eigen::MatrixXd vertices;          ///< #V×3, input frame
  std::vector<int> roi_faces;        ///< the region ARAP deformed
  std::vector<int> control_vertices; ///< one per handle
  nlohmann::json summary;            ///< log.jsonl's one line: method, handle errors, time
};

/// \throw InvalidInput naming the spec (bad options, a handle outside the region, two handles
/// on one control vertex), and what arap_deform throws.
ArapJobResult run_arap_job(const Mesh& mesh, const ResolvedEdit& resolved, const std::string& spec_name,
                           const ArapJobOptions& options = {});

/// Writes what `dragd3d arap` writes into `out_dir` (created if missing): the deformed mesh in the
/// input's format, name and vertex order, spec.resolved.json and log.jsonl (one line), each
/// atomically. Returns the mesh's path. \throw IoError when the folder cannot be written.
std::filesystem::path write_arap_outputs(const std::filesystem::path& out_dir, const Mesh& mesh, const EditSpec& spec,
                                         const ResolvedEdit& resolved, const ArapJobResult& result);

}  // namespace dragd3d
