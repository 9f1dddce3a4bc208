// Contact sheets: per-view renders tiled into one image, and the before/after sheet of an edit
// (canonical views of the input on the top row, of the result below).
#pragma once

#include <string>
#include <vector>

#include "dragd3d/render/camera.h"
#include "dragd3d/render/image_io.h"
#include "dragd3d/render/overlay.h"
#include "dragd3d/render/renderer.h"

namespace dragd3d {

/// Tiles equally sized images into rows of `columns`, `gap` pixels apart, on `background`.
/// \throw InvalidInput on an empty list or differing sizes/channels.
Image contact_sheet(const std::vector<Image>& tiles, int columns, Rgb background = {255, 255, 255}, int gap = 4);

/// Renders each camera without autograd and returns 8-bit RGB images.
std::vector<Image> render_images(const RenderMesh& mesh, const std::vector<Camera>& cameras,
                                 const RenderOptions& options = {});

/// Preview options: white background and a little ambient light so back-lit parts stay visible.
RenderOptions preview_options();

/// The before/after sheet for `dragd3d edit`: the canonical views ("front,side,back,top" by
/// default) of `before` on the top row and of `after` (same faces, deformed positions) below.
Image before_after_sheet(const RenderMesh& before, const RenderMesh& after, const std::string& views = "front,side,back,top",
                         int resolution = 512, const RenderOptions& options = preview_options());

}  // namespace dragd3d
