// A small picture of one edit for tables of results (`dragd3d batch`'s summary.html): the input
// and the result side by side, one framing shared so the two stay comparable, seen from the
// canonical view that shows the handles' motion best (a drag towards the camera shows nothing).
#pragma once

#include <Eigen/Core>

#include "dragd3d/mesh/mesh.h"
#include "dragd3d/render/camera.h"
#include "dragd3d/render/image_io.h"

namespace dragd3d {

/// Of the canonical views front, side and top (camera.h), the one whose image plane holds the
/// largest part of the mean handle displacement `displacement` (any frame: only its direction
/// counts); front when there is no motion.
Camera thumbnail_view(const Eigen::Vector3d& displacement);

/// Two `size`×`size` tiles, before | after, on white. `result` #V×3 (input frame, the input's
/// faces); `normalisation` the edit's; `view` the camera's direction in the normalised frame
/// (its distance is set by the framing). \throw InvalidInput on a vertex count mismatch.
Image before_after_thumbnail(const Mesh& input, const Eigen::MatrixXd& result, const Normalisation& normalisation,
                             const Camera& view, int size = 160);

}  // namespace dragd3d
