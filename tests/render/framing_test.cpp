// frame_views: pictures for people fill their tiles (issue: "every picture shows the object
// small"), before and after share one framing, and nothing is cut off.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include "dragd3d/core/error.h"
#include "dragd3d/render/camera.h"
#include "dragd3d/render/contact_sheet.h"
#include "dragd3d/render/renderer.h"
#include "render_fixtures.h"

namespace dragd3d {
namespace {

// Fraction of the tile that the non-background pixels span along the longer side, and whether
// any object pixel touches the border.
struct Span {
  double fill = 0;
  bool touches_border = false;
};

Span span_of(const Image& img) {
  int x0 = img.width, x1 = -1, y0 = img.height, y1 = -1;
  for (int y = 0; y < img.height; ++y)
    for (int x = 0; x < img.width; ++x) {
      const std::uint8_t* p = img.at(x, y);
      if (p[0] > 245 && p[1] > 245 && p[2] > 245) continue;  // white background
      x0 = std::min(x0, x), x1 = std::max(x1, x), y0 = std::min(y0, y), y1 = std::max(y1, y);
    }
  Span s;
  if (x1 < 0) return s;
  s.fill = std::max(x1 - x0 + 1, y1 - y0 + 1) / static_cast<double>(img.width);
  s.touches_border = x0 == 0 || y0 == 0 || x1 == img.width - 1 || y1 == img.height - 1;
  return s;
}

// An elongated blob (a sphere stretched 2 : 1 : 0.6), normalised as every picture is.
RenderMesh blob(Eigen::MatrixXd& Vn) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  test::uv_sphere(1.0, 24, 48, V, F);
  V.col(0) *= 2.0;
  V.col(2) *= 0.6;
  Vn = apply_normalisation(V, bounding_box_normalisation(V));
  return make_render_mesh(Vn, F);
}

TEST(FrameViews, TheObjectFillsEveryTileAndIsNotCut) {
  Eigen::MatrixXd Vn;
  const RenderMesh mesh = blob(Vn);
  c10::AutoGradMode no_grad(false);
  const std::vector<Camera> paper = canonical_views("front,side,back,top", 128);
  const std::vector<Camera> framed = frame_views(paper, {Vn});
  const std::vector<Image> small = render_images(mesh, paper, preview_options());
  const std::vector<Image> big = render_images(mesh, framed, preview_options());
  for (size_t b = 0; b < framed.size(); ++b) {
    const Span s = span_of(big[b]), p = span_of(small[b]);
    EXPECT_GE(s.fill, 0.80) << "view " << b;
    EXPECT_FALSE(s.touches_border) << "view " << b << " is cut off";
    EXPECT_LT(p.fill, 0.7) << "view " << b << ": the paper's distance should show it small";
    // Only the distance changes.
    EXPECT_EQ(framed[b].azimuth_deg, paper[b].azimuth_deg);
    EXPECT_EQ(framed[b].elevation_deg, paper[b].elevation_deg);
    EXPECT_EQ(framed[b].fov_deg, paper[b].fov_deg);
  }
}

TEST(FrameViews, SharedPointSetsGiveOneFramingThatFitsBoth) {
  Eigen::MatrixXd Vn;
  blob(Vn);
  Eigen::MatrixXd moved = Vn;
  moved.col(1).array() += 0.4;  // the "after" reaches further up
  const std::vector<Camera> views = canonical_views("front,side", 64);
  const std::vector<Camera> both = frame_views(views, {Vn, moved});
  const std::vector<Camera> before = frame_views(views, {Vn});
  for (size_t b = 0; b < views.size(); ++b) {
    EXPECT_GT(both[b].distance, before[b].distance);  // room for the moved points
    for (const Eigen::MatrixXd* P : {&Vn, &moved})
      for (Eigen::Index i = 0; i < P->rows(); ++i) {
        const Eigen::Vector3d q = project_to_ndc(both[b], P->row(i).transpose());
        EXPECT_LE(std::max(std::abs(q.x()), std::abs(q.y())), 0.92 + 1e-9);
      }
  }
  EXPECT_THROW(frame_views(views, {}), InvalidInput);
  EXPECT_THROW(frame_views(views, {Vn}, 1.5), InvalidInput);
}

}  // namespace
}  // namespace dragd3d
