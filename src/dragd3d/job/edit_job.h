// One DragD3D edit as a job, for every front end (`dragd3d edit`, `dragd3d serve`, `dragd3d batch`):
// the specification with its overrides, the mesh, the resolved handles, the diffusion prior, the
// iteration loop with its hooks (progress, cancellation, handle targets changed while it runs) and
// the outputs of `dragd3d edit` (the mesh, log.jsonl, spec.resolved.json, the pictures and
// report.html of edit_outputs.h), with the clean-up of a failed run.
//
// Overrides are one JSON object merged into the specification (RFC 7386 merge patch: objects merge
// key by key, anything else replaces, null removes) before it is parsed, so a CLI flag, a server
// request and a batch manifest's "overrides" are checked by the parser with the spec's own
// messages. The one exception to "the spec's own rules": a relative "output" in the overrides is
// relative to `overrides_base` (the CLI: the current folder), not to the specification's folder.
#pragma once

#include <Eigen/Core>
#include <filesystem>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "dragd3d/deform/edit.h"
#include "dragd3d/deform/edit_spec.h"
#include "dragd3d/mesh/mesh.h"
#include "dragd3d/mesh/reference_check.h"

namespace dragd3d {

class DiffusionPrior;

/// The specification file `path` with `overrides` merged in (see the file comment).
/// \throw IoError, InvalidInput as parse_edit_spec, naming the file and the field.
EditSpec load_edit_spec(const std::filesystem::path& path, const nlohmann::json& overrides = nlohmann::json::object(),
                        const std::filesystem::path& overrides_base = {});

/// The same for a specification held in memory: relative paths resolve against `base_dir`,
/// messages name `name`.
EditSpec load_edit_spec_json(const nlohmann::json& spec, const std::filesystem::path& base_dir,
                             const std::string& name, const nlohmann::json& overrides = nlohmann::json::object(),
                             const std::filesystem::path& overrides_base = {});

/// RFC 7386 merge patch of `patch` into `target` (a copy): objects merge recursively, null
/// removes the key, every other value replaces.
nlohmann::json merge_overrides(nlohmann::json target, const nlohmann::json& patch);

struct EditJobOptions {
  bool write_outputs = true;  ///< false: nothing is written (the server keeps the result in memory)
  bool renders = true;        ///< previews, frames, before/after images (with write_outputs)
  bool report = true;         ///< report.html (with write_outputs)
  bool quiet = false;         ///< no info lines from the outputs
  /// Where the job's own info lines go (model loading); unset: nowhere.
  std::function<void(const std::string&)> info;
  /// Asked before the mesh's material libraries and textures are opened (the server's root).
  ReferenceCheck reference_check;
};

/// What the loop asks its front end, each optional.
struct EditJobHooks {
  /// After each iteration, with its log.jsonl line.
  std::function<void(Edit& edit, const LossTerms& terms, const nlohmann::json& log_line)> on_iteration;
  /// Polled after each iteration: true stops the run after it (the result is marked partial).
  std::function<bool()> cancelled;
  /// Polled before each iteration: new targets for every handle (input frame), applied with
  /// Edit::set_targets — the optimisation goes on from its current parameters.
  std::function<std::optional<std::vector<Eigen::Vector3d>>()> new_targets;
};

/// The end of a run.
struct EditJobResult {
  bool partial = false;         ///< stopped by `cancelled` before the last iteration
  int64_t iterations_done = 0;
  LossTerms final_terms;        ///< at the final parameters
  int flipped_faces = 0;
  nlohmann::json summary;       ///< log.jsonl's final line
  Eigen::MatrixXd vertices;     ///< the result, input frame
  double seconds = 0;           ///< the loop's wall time
};

class EditJob {
 public:
  /// Reads the mesh, resolves the specification, loads the prior (prior ≠ "none") and builds the
  /// Edit (the Poisson factorisation). Writes nothing, so bad input leaves no files.
  /// \throw InvalidInput, IoError, ModelLoadError, SolverError with a one-line message.
  EditJob(EditSpec spec, EditJobOptions options = {});
  ~EditJob();
  EditJob(const EditJob&) = delete;
  EditJob& operator=(const EditJob&) = delete;

  /// Runs the remaining iterations, applying the spec's target_schedule. With write_outputs: creates the output folder, writes
  /// log.jsonl, the mesh (the input's format and name), spec.resolved.json and the pictures;
  /// a run that throws leaves the folder as it found it. Callable once.
  /// \throw Error (out of memory with advice, a non-finite loss, an unwritable output folder).
  EditJobResult run(const EditJobHooks& hooks = {});

  /// One iteration of run()'s loop, for front ends that step an edit themselves (the Python
  /// module): the target_schedule's change for this iteration, `hooks.new_targets`, Edit::step
  /// with run()'s error messages and the finiteness check. Writes nothing. Returns the
  /// iteration's terms and sets `log_line` to its log.jsonl line.
  /// \throw Error as run().
  LossTerms step(const EditJobHooks& hooks, nlohmann::json& log_line);

  /// log.jsonl's final line at the current parameters (evaluates the losses once).
  nlohmann::json summary(bool partial);

  const EditSpec& spec() const { return spec_; }
  /// The mesh the edit works on: the file's, with its faces on the weld's representatives when
  /// it was welded (the same vertices, the welded-away ones in no face).
  const Mesh& mesh() const { return mesh_; }
  /// The mesh as the file holds it.
  const Mesh& input_mesh() const { return welded_ ? input_ : mesh_; }
  /// Vertices of mesh() (#V×3, e.g. Edit::vertices()) as the file's: each welded-away vertex at
  /// its representative's position (moved by its displacement where it was only within the
  /// tolerance of it). Without a weld, `V` itself.
  Eigen::MatrixXd output_vertices(const Eigen::MatrixXd& V) const;
  /// The file's mesh at output_vertices(V), its normals recomputed (mesh/normals.h): what is written.
  Mesh output_mesh(const Eigen::MatrixXd& V) const;
  const ResolvedEdit& resolved() const { return resolved_; }
  const nlohmann::json& resolved_json() const { return resolved_json_; }
  Edit& edit() { return *edit_; }
  const Edit& edit() const { return *edit_; }
  const DiffusionPrior* prior() const { return prior_.get(); }

 private:
  EditSpec spec_;
  EditJobOptions options_;
  Mesh mesh_;
  Mesh input_;                     ///< the file's mesh when welded (mesh_ holds the welded faces)
  bool welded_ = false;
  Eigen::VectorXi representative_; ///< the weld's (mesh/weld.h), when welded
  ResolvedEdit resolved_;
  nlohmann::json resolved_json_;
  std::unique_ptr<DiffusionPrior> prior_;
  std::unique_ptr<Edit> edit_;
  bool ran_ = false;
};

/// One log.jsonl line for the iteration `t` (with the prior's numbers when `prior` is set).
nlohmann::json edit_log_line(const LossTerms& t, const DiffusionPrior* prior = nullptr);

}  // namespace dragd3d
