// The edit specification (DESIGN §3): one JSON file that says which mesh, which handles go where,
// the region of influence, the rigidity mask, the mode and weights, the prior and the schedule.
// Parsing is strict (unknown keys are errors at every level, every number must be finite) and
// every error names the file and the field. Paths are relative to the specification's folder.
// Resolving a specification against its mesh turns every handle into a surface point (face +
// barycentric) with an absolute target, and yields the EditSettings an Edit runs on; the
// resolved specification (every default filled in) repeats the run exactly.
//
// The JSON Schema is schema/edit_spec.schema.json; edit_spec_key_sets() lists the keys this
// parser accepts so a test keeps the two in step.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <filesystem>
#include <map>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "dragd3d/deform/edit.h"
#include "dragd3d/deform/losses.h"
#include "dragd3d/deform/parameters.h"
#include "dragd3d/deform/weights.h"
#include "dragd3d/geometry/poisson.h"
#include "dragd3d/mesh/mesh.h"
#include "dragd3d/render/camera.h"

namespace dragd3d {

/// A set of faces: `"all"`, `{"faces": [...]}`, `{"vertices": [...]}` (faces whose three corners
/// are listed) or `{"sphere": {"center": [x, y, z], "radius": r}}` (faces with a corner inside,
/// input frame, distance ≤ r).
struct FaceSelection {
  enum class Kind { All, Faces, Vertices, Sphere };
  Kind kind = Kind::All;
  std::vector<int> indices;
  Eigen::Vector3d center = Eigen::Vector3d::Zero();
  double radius = 0;
  nlohmann::json as_json() const;
};

/// One handle as written: where it starts and where it should go.
struct HandleSpec {
  enum class Source { Vertex, Face, Screen };
  enum class Goal { Target, Offset, TargetScreen };
  Source source = Source::Vertex;
  int vertex = -1;
  int face = -1;
  Eigen::Vector3d barycentric = Eigen::Vector3d::Zero();
  Eigen::Vector2d screen = Eigen::Vector2d::Zero();
  Goal goal = Goal::Target;
  Eigen::Vector3d target = Eigen::Vector3d::Zero();  ///< absolute (Target) or offset (Offset)
  Eigen::Vector2d target_screen = Eigen::Vector2d::Zero();
  std::optional<Eigen::Vector3d> source_position;    ///< checked against the handle's point
  nlohmann::json resolved_from;                      ///< informational (written by resolution)
};

/// The reference view screen handles are given on (DESIGN §1.7), in the normalised frame.
struct ReferenceView {
  double elevation_deg = 15, azimuth_deg = 0, distance = 3, fov_deg = 60;
  int resolution = 512;
  Eigen::Vector3d up{0, -1, 0};
  Camera camera() const;
};

/// Targets changed during a run (the editor's drags, replayed by `dragd3d edit`): before
/// iteration `iteration`, every handle's target becomes `targets` (input frame, handle order).
struct TargetChange {
  int64_t iteration = 0;
  std::vector<Eigen::Vector3d> targets;
};

/// The default weld tolerance, relative to the bounding-box diagonal: far below any edge of a real
/// mesh, far above the rounding of coordinates a float32 exporter wrote (≈ 6e-8 relative).
inline constexpr double kDefaultWeldTolerance = 1e-6;

/// A parsed specification (defaults filled in, nothing resolved against the mesh yet).
struct EditSpec {
  std::filesystem::path spec_path;  ///< the file (for messages); empty for in-memory text
  std::string name = "spec";        ///< the file name used in messages
  std::filesystem::path mesh;       ///< resolved against the spec's folder
  std::string prompt, negative_prompt;
  std::vector<HandleSpec> handles;
  ReferenceView reference_view;
  std::optional<Normalisation> normalisation;  ///< empty: the bounding-box rule of DESIGN §1.6
  FaceSelection region;                        ///< default "all"
  std::optional<FaceSelection> rigid;          ///< default: no mask
  DeformMode mode = DeformMode::Default;
  double front_azimuth_deg = 0;
  WeightSettings weights;
  double weight_user = 50, weight_boundary = 100;
  RegNorm reg_norm = RegNorm::L2;
  Parameterisation parameterisation = Parameterisation::RotationStretch;  ///< "vertex": the paper's "w/o Jacobian"
  bool regulariser = true;  ///< false: L_reg off, the paper's Fig. ablation_reg
  bool fold_guard = true;   ///< false: no L_fold and no step refusal (the released code's model)
  double weight_fold = 20;  ///< weights.fold: λ_fold
  BoundaryMode boundary = BoundaryMode::Soft;
  double weight_prior = 1;    ///< weights.prior: scales the prior's gradient (0: geometry-only result)
  std::string prior = "dds";  ///< "dds", "sds" or "none"
  std::string model = "stabilityai/stable-diffusion-2-1-base";
  /// What a single-file `model` does not hold (diffusion/single_file.h ModelOptions; `--model-config`,
  /// `--tokenizer`, `--prediction`): paths resolved against the spec's folder, empty: none.
  std::filesystem::path model_config, tokenizer;
  std::string prediction;  ///< "" (the model's), "epsilon" or "v"
  /// Welding coincident vertices before the edit (docs/mesh.md "Triangle soups"): "auto" (weld a
  /// clear triangle soup, with a warning), "on" (weld), "off"; within weld_tolerance × the
  /// bounding-box diagonal.
  std::string weld = "auto";
  double weld_tolerance = kDefaultWeldTolerance;
  // The diffusion prior (DESIGN §1.4–1.6).
  int views = 4;                   ///< random cameras per iteration
  bool fixed_views = false;        ///< view_sampling "fixed": the paper's four canonical views, elevation 0
  bool texture = true;             ///< false: the prior's renders show base colours only (the paper's "without texture")
  int resolution = 512;            ///< training render size (a multiple of the model's VAE factor, 8 for SD)
  double guidance_scale = 100;     ///< classifier-free guidance
  double grad_scale = 2e-5;        ///< DDS/SDS gradient scale
  double t_min = 0.02, t_max = 0.98;  ///< t_range, fractions of the training timesteps
  std::string dtype = "float32";   ///< network dtype: float32 (CPU, CUDA), float16 / bfloat16 (CUDA)
  bool vae_checkpointing = false;  ///< recompute the VAE encoder in backward, one view at a time
  /// The prior's render operators after the rasteriser (render/render_backend.h): "auto" (the CPU
  /// kernels on the CPU, the tensor backend on a GPU), "cpu" or "tensor".
  std::string render_backend = "auto";
  /// The prior's rasteriser: "auto" (the device's), "cpu" (on the host, only the [B, H, W, 4]
  /// buffer moving to the device) or "cuda".
  std::string rasterizer = "auto";
  // What the user sees.
  int preview_every = 100;         ///< preview contact sheet every N iterations (0: none)
  int frame_every = 0;             ///< frame sequence every N iterations (0: none)
  int iterations = 2000;
  std::vector<TargetChange> target_schedule;  ///< increasing iterations, each with one target per handle
  std::uint64_t seed = 0;
  std::string device = "cpu";
  double learning_rate = 0.005;
  double lr_decay = 0.0002;  ///< when the file has none: default_lr_decay(*this)
  Optimiser optimiser = Optimiser::AdanProx;  ///< "adan_prox" (converges) or "adan" (the released code's dynamics)
  std::filesystem::path output;  ///< default: out/<spec file stem> beside the spec
};

/// lr_decay when the specification gives none: the released code's 0.0002, except for a
/// geometry-only edit (prior "none" or weights.prior 0) with adan_prox, 0.0001. Adan's oscillation across L_bd's
/// kink needed the step to shrink; adan_prox's iterates settle, so the step can stay larger for
/// longer, and the handles get closer in the same iterations (docs/edit.md "Convergence"). Edits
/// with a prior keep the released schedule (the paper's guided results were made with it).
double default_lr_decay(const EditSpec& spec);

/// Reads and validates a specification file.
/// \throw IoError when unreadable; \throw InvalidInput naming the file and field otherwise
/// (unknown key, wrong type, non-finite number, missing mesh file, ...).
EditSpec parse_edit_spec(const std::filesystem::path& path);

/// The same for JSON text; relative paths resolve against `base_dir`, messages use `name`.
/// Bare NaN / Infinity tokens (not JSON) are reported as non-finite numbers at their field.
EditSpec parse_edit_spec_text(const std::string& text, const std::filesystem::path& base_dir,
                              const std::string& name = "spec");

/// Checks fields that need no mesh (iterations > 0, known prior/device names, ...).
/// Parsing calls it; call it again after changing fields (CLI overrides).
void validate_edit_spec(const EditSpec& spec);

/// A specification resolved against its mesh.
struct ResolvedEdit {
  EditSettings settings;               ///< what Edit runs (handles as surface points, input frame)
  std::vector<Eigen::Vector3d> handle_points;  ///< each handle's rest position (input frame)
  std::vector<HandleSpec> handles;     ///< the handles as face + barycentric + target
};

/// Tolerance of the `source_position` check, relative to the bounding-box diagonal.
inline constexpr double kSourcePositionTolerance = 1e-4;
/// Tolerance on Σ barycentric = 1 and on each weight ≥ 0.
inline constexpr double kBarycentricTolerance = 1e-6;

/// Resolves `spec` against `mesh`: normalisation, region, rigidity mask, handles (screen picks,
/// vertex → an incident face in the region), targets (offsets, screen targets at the handle's
/// depth), and the `source_position` checks.
/// \throw InvalidInput naming the field (index out of range, empty region, handle outside the
/// region, screen point that hits no surface, source_position mismatch, ...).
ResolvedEdit resolve_edit_spec(const EditSpec& spec, const Mesh& mesh);

/// The resolved specification as JSON: every default filled in, handles as face + barycentric +
/// target (with `source_position` and `resolved_from`), absolute paths. Parsing it gives the same
/// run.
nlohmann::json resolved_spec_json(const EditSpec& spec, const ResolvedEdit& resolved);

/// The keys the parser accepts, per object: "" (top level), "handles[]", "reference_view",
/// "normalisation", "region", "region.sphere", "rigid", "rigid.sphere", "weights",
/// "weights.overrides[]".
const std::map<std::string, std::vector<std::string>>& edit_spec_key_sets();

/// The faces `selection` picks on (V, F) (sorted, unique). `field` names it in messages.
std::vector<int> select_faces(const FaceSelection& selection, const Eigen::MatrixXd& V, const Eigen::MatrixXi& F,
                              const std::string& field);

}  // namespace dragd3d
