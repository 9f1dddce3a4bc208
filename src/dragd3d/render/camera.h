// Cameras in the reference convention (DESIGN §1.6): an eye on a sphere around the origin looking
// at it, OpenGL look-at and perspective, up vector (0, −1, 0), image row 0 at NDC y = −1; the
// released random-view distribution, canonical views, and exact picking of the surface point under
// a pixel (the reference's handle selection, DESIGN §1.7). Eigen only; no torch here.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <random>
#include <string>
#include <vector>

namespace dragd3d {

/// A perspective camera looking at the origin. Angles in degrees, distances in the normalised
/// frame (DESIGN §1.6). Pixel (x, y) of a width×height image has its centre at
/// NDC ((x + 0.5)/W·2 − 1, (y + 0.5)/H·2 − 1): row 0 is NDC y = −1, which with up = (0, −1, 0)
/// is the world's top.
struct Camera {               // DESIGN §1.6 reference convention
  double elevation_deg = 15, azimuth_deg = 0, distance = 3, fov_deg = 60;  // vertical fov
  int width = 512, height = 512;
  Eigen::Vector3d up{0, -1, 0};
  double near = 1, far = 50;
  double shift_x = 0, shift_y = 0;  // principal point offset in NDC (0: the image centre; frame_views sets it)
  Eigen::Vector3d eye() const;              // d·(cos e·sin a, sin e, cos e·cos a), looking at origin
  Eigen::Matrix4d view() const;             // world → camera, OpenGL look-at
  Eigen::Matrix4d projection() const;       // OpenGL perspective; image row 0 at NDC y = −1
  Eigen::Matrix4d view_projection() const;
};

/// A point on the surface: face index, barycentrics in F's corner order, its NDC depth (z/w) and
/// its world position.
struct SurfacePick {
  int face = -1;
  Eigen::Vector3d barycentric = Eigen::Vector3d::Zero();
  double ndc_depth = 0;
  Eigen::Vector3d point = Eigen::Vector3d::Zero();
};

/// The triangle visible at the centre of pixel (x, y) — NDC ((x+0.5)/W·2−1, (y+0.5)/H·2−1) — and
/// its perspective-correct barycentrics (in F's corner order), by exact ray casting against every
/// face (both sides). face = -1 when background.
/// `V` #V×3 positions in the camera's (normalised) frame, `F` #F×3.
/// \throw InvalidInput when (x, y) is outside the image or F indexes outside V.
SurfacePick pick_surface_point(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F, const Camera& camera, int x,
                               int y);

/// The same for an arbitrary NDC point (ndc_x, ndc_y) in [−1, 1]².
SurfacePick pick_surface_point_ndc(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F, const Camera& camera,
                                   double ndc_x, double ndc_y);

/// World point at NDC (x, y, z) through the inverse view-projection.
Eigen::Vector3d unproject_ndc(const Camera& camera, double ndc_x, double ndc_y, double ndc_z);

/// World point → NDC (x, y, z) (after the perspective divide).
Eigen::Vector3d project_to_ndc(const Camera& camera, const Eigen::Vector3d& point);

/// World point → continuous pixel coordinates (x, y) (pixel centres at integer + 0.5).
Eigen::Vector2d project_to_pixel(const Camera& camera, const Eigen::Vector3d& point);

/// The released code's random-view distribution (DESIGN §1.6).
struct RandomViewOptions {
  double azimuth_min_deg = -180, azimuth_max_deg = 180;  ///< U[min, max)
  double elevation_scale_deg = 90, elevation_beta = 5;    ///< elevation = scale·Beta(1, beta)
  double distance_min = 3, distance_max = 5;              ///< U[min, max]
  double fov_deg = 60;
  int resolution = 512;
};

/// A seeded source of random cameras. Uses std::mt19937_64 seeded with `seed` and its own
/// uniform mapping (53 random bits → [0, 1)), so the same seed gives the same cameras with every
/// standard library. Beta(1, b) is sampled by inversion: 1 − (1 − u)^(1/b). Per camera the draws
/// are, in order: azimuth, elevation, distance.
class RandomViewSampler {
 public:
  explicit RandomViewSampler(std::uint64_t seed, RandomViewOptions options = {});
  /// The next `count` cameras.
  std::vector<Camera> sample(int count);
  Camera next();

 private:
  double uniform01();
  std::mt19937_64 rng_;
  RandomViewOptions options_;
};

/// Canonical preview views by name: "front" (azimuth 0), "side" (90), "back" (180 ≡ −180), all at
/// elevation 15° and distance 3 as the reference view; "top" (elevation 89°: exactly 90° would make
/// the look-at degenerate with up = (0, −1, 0)). Vertical fov 60°, resolution×resolution.
/// \throw InvalidInput on an unknown name.
Camera canonical_view(const std::string& name, int resolution = 512);

/// canonical_view for each name of a comma-separated list ("front,side,back,top").
std::vector<Camera> canonical_views(const std::string& names, int resolution = 512);

/// `count` cameras evenly spaced in azimuth starting at 0 (elevation 15°, distance 3).
std::vector<Camera> turntable_views(int count, int resolution = 512, double elevation_deg = 15, double distance = 3);

/// Pictures for people (previews, before/after, `dragd3d render`), not the training cameras: each
/// camera's distance set so that the points of every set in `point_sets` (normalised frame, #P×3)
/// span `fill` of the image along the longer side of their picture, centred by the principal
/// point's shift (shift_x, shift_y). Sharing `point_sets` (e.g. the input and the result) gives one framing.
/// Direction, fov and resolution are kept; the near plane comes in with the camera.
/// \throw InvalidInput when no set holds a point or fill is not in (0, 1].
std::vector<Camera> frame_views(std::vector<Camera> cameras, const std::vector<Eigen::MatrixXd>& point_sets,
                                double fill = 0.92);

/// The normalisation of DESIGN §1.6: vertices map to (v − center)·scale.
struct Normalisation {
  Eigen::Vector3d center = Eigen::Vector3d::Zero();
  double scale = 1.0;
};

/// Bounding-box rule: centre of the bounding box, scale so the longest side is 2.
/// \throw InvalidInput on an empty or degenerate (all points equal) V.
Normalisation bounding_box_normalisation(const Eigen::MatrixXd& V);

/// (V − center)·scale, row by row.
Eigen::MatrixXd apply_normalisation(const Eigen::MatrixXd& V, const Normalisation& n);

}  // namespace dragd3d
