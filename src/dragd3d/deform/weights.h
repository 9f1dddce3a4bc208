// Per-face weights (a, b, c, d) of the geometric regulariser (paper eq. (geo_reg), §3.4; DESIGN
// §1.3): from the deformation mode, global and per-face overrides, and the rigidity mask, which
// is added on top of everything else.
#pragma once

#include <Eigen/Core>
#include <optional>
#include <string>
#include <vector>

namespace dragd3d {

/// The deformation modes of DESIGN §1.3.
enum class DeformMode {
  Default,   ///< a = 0.6, b = 0.12, c = 0, d = 0
  Stretch,   ///< inhibit rotation: a = 100, b = 1, c = 0, d = 100
  Rotation,  ///< the released code's third mode: a = 5, b = 100, c = 100, d = 0
};

/// "default" / "stretch" / "rotation". \throw InvalidInput naming `field` on another name.
DeformMode parse_deform_mode(const std::string& name, const std::string& field = "mode");
std::string to_string(DeformMode mode);

/// a: rotation smoothness (‖R_i − R_j‖), b: stretch smoothness (‖S_i − S_j‖),
/// c: stretch towards identity (‖S_i − I‖), d: rotation towards identity (‖R_i − I‖).
struct RegWeights {
  double a = 0.6, b = 0.12, c = 0, d = 0;
};

/// The table of DESIGN §1.3 for `mode`.
RegWeights mode_weights(DeformMode mode);

/// An override of some weights on a set of faces (full-mesh face indices).
struct FaceWeightOverride {
  std::vector<int> faces;
  std::optional<double> a, b, c, d;
};

/// Everything that decides the per-face weights of one edit.
struct WeightSettings {
  DeformMode mode = DeformMode::Default;
  std::optional<double> a, b, c, d;              ///< global overrides of the mode's values
  std::vector<FaceWeightOverride> overrides;     ///< applied in order after the global values
  double rigid_b = 100, rigid_c = 100;           ///< added on rigidity-mask faces
};

/// Per-face weights over the ROI. a, b, c, d are #ROI-face vectors; `rigid` marks mask faces.
/// The mask's b is already added into `b`; its c lives in `rigid_c` (a separate identity term,
/// averaged over the masked faces only, DESIGN §1.3).
struct FaceWeights {
  Eigen::VectorXd a, b, c, d;
  std::vector<char> rigid;   ///< 1 on rigidity-mask faces
  double rigid_c = 0;
  int num_rigid() const;
};

/// Resolves `settings` on the ROI. `roi_faces` are the ROI's full-mesh face indices in ROI order;
/// `rigid_faces` full-mesh indices (faces outside the ROI are ignored); override faces outside
/// the ROI are ignored too. Order: mode table → global a..d → overrides in order → mask on top.
FaceWeights face_weights(const WeightSettings& settings, const std::vector<int>& roi_faces,
                         const std::vector<int>& rigid_faces);

}  // namespace dragd3d
