#include "dragd3d/job/thumbnail.h"

#include <ATen/ATen.h>

#include "dragd3d/core/check.h"
#include "dragd3d/render/contact_sheet.h"

namespace dragd3d {

Camera thumbnail_view(const Eigen::Vector3d& displacement) {
  Camera best = canonical_view("front");
  double best_seen = -1;
  for (const char* name : {"front", "side", "top"}) {
    const Camera c = canonical_view(name);
    const Eigen::Vector3d eye = c.eye().normalized();
    const double seen = (displacement - displacement.dot(eye) * eye).norm();
    if (seen > best_seen * (1 + 1e-9)) best = c, best_seen = seen;
  }
  return best;
}

Image before_after_thumbnail(const Mesh& input, const Eigen::MatrixXd& result, const Normalisation& normalisation,
                             const Camera& view, int size) {
  DRAGD3D_CHECK(result.rows() == input.V.rows() && result.cols() == 3,
                "thumbnail: the result has {} vertices, the input {}", result.rows(), input.V.rows());
  DRAGD3D_CHECK(size > 0, "thumbnail: size must be positive, got {}", size);
  c10::AutoGradMode no_grad(false);
  Camera c = view;
  c.width = c.height = size;
  const Eigen::MatrixXd before_n = apply_normalisation(input.V, normalisation);
  const Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor> after_n = apply_normalisation(result, normalisation);
  const std::vector<Camera> cams = frame_views({c}, {before_n, after_n});
  const RenderMesh before = make_render_mesh(input, normalisation);
  const RenderMesh after = before.with_positions(
      at::from_blob(const_cast<double*>(after_n.data()), {after_n.rows(), 3}, at::kDouble).to(before.V.scalar_type()));
  std::vector<Image> tiles = render_images(before, cams, preview_options());
  const std::vector<Image> a = render_images(after, cams, preview_options());
  tiles.insert(tiles.end(), a.begin(), a.end());
  return contact_sheet(tiles, 2);
}

}  // namespace dragd3d
