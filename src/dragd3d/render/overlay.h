// Overlays on rendered images in the paper's colours: handles red, targets blue, region of
// influence light green, rigidity mask blue. Plain data in (pixel positions, face index sets,
// per-pixel face ids), so the renderer does not depend on the edit specification.
#pragma once

#include <ATen/core/Tensor.h>

#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "dragd3d/render/camera.h"
#include "dragd3d/render/image_io.h"

namespace dragd3d {

struct Rgb {
  std::uint8_t r = 0, g = 0, b = 0;
};

/// The paper's overlay colours.
inline constexpr Rgb kHandleColor{255, 0, 0};        ///< red
inline constexpr Rgb kTargetColor{0, 0, 255};        ///< blue
inline constexpr Rgb kRoiColor{144, 238, 144};       ///< light green
inline constexpr Rgb kRigidColor{40, 90, 255};       ///< blue (a lighter one than targets: drawn as a tint)

/// Per-pixel face ids (−1 background) of view `view` of `rast` [B, H, W, 4]: H·W ints, row-major.
std::vector<int> face_id_buffer(const at::Tensor& rast, int view);

/// Blends `color` with weight `opacity` into every pixel whose face id is in `faces`.
/// `face_ids` H·W from face_id_buffer. \throw InvalidInput on size mismatch.
void tint_faces(Image& image, const std::vector<int>& face_ids, const std::vector<int>& faces, Rgb color,
                double opacity = 0.5);

/// A filled disc of `radius` pixels centred at continuous pixel position (x, y) (pixel centres at
/// integer + 0.5), with a one-pixel white outline when `outline`, blended with `opacity`. Parts
/// outside the image are clipped.
void draw_disc(Image& image, double x, double y, double radius, Rgb color, bool outline = true, double opacity = 1.0);

/// A line segment of `width` pixels between two continuous pixel positions.
void draw_line(Image& image, double x0, double y0, double x1, double y1, Rgb color, double width = 1.5);

/// The depth test of overlay markers: for each point (the frame `camera` sees), whether it is in
/// front of the surface rasterised in view `view` of `rast` [B, H, W, 4] at the pixel it projects
/// to (background, outside the image, or the surface there no nearer than the point by more than
/// `tolerance` × the point's distance along the view axis: a handle on the surface is visible).
/// A hidden handle is drawn faded instead of over the mesh that hides it (a back view).
std::vector<char> points_visible(const at::Tensor& rast, int view, const Camera& camera,
                                 const std::vector<Eigen::Vector3d>& points, double tolerance = 0.01);

/// The opacity of a marker that points_visible found hidden.
inline constexpr double kHiddenMarkerOpacity = 0.3;

}  // namespace dragd3d
