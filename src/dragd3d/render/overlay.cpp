#include "dragd3d/render/overlay.h"

#include <ATen/ATen.h>

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <unordered_set>

#include "dragd3d/core/check.h"

namespace dragd3d {

namespace {
void blend(Image& image, int x, int y, Rgb c, double a) {
  if (x < 0 || y < 0 || x >= image.width || y >= image.height || a <= 0) return;
  a = std::min(1.0, a);
  std::uint8_t* p = image.at(x, y);
  const std::uint8_t rgb[3] = {c.r, c.g, c.b};
  for (int k = 0; k < std::min(3, image.channels); ++k)
    p[k] = static_cast<std::uint8_t>(std::lround(p[k] * (1 - a) + rgb[k] * a));
  if (image.channels == 4) p[3] = static_cast<std::uint8_t>(std::max<double>(p[3], 255 * a));
}
}  // namespace

std::vector<int> face_id_buffer(const at::Tensor& rast, int view) {
  DRAGD3D_CHECK(rast.defined() && rast.dim() == 4 && rast.size(3) == 4 && view >= 0 && view < rast.size(0),
                "face_id_buffer: rast must be [B, H, W, 4] with view < B");
  const at::Tensor ids = (rast[view].select(2, 3).detach().to(at::kCPU, at::kLong) - 1).contiguous();
  std::vector<int> out(static_cast<size_t>(ids.numel()));
  const int64_t* p = ids.data_ptr<int64_t>();
  for (size_t i = 0; i < out.size(); ++i) out[i] = static_cast<int>(p[i]);
  return out;
}

void tint_faces(Image& image, const std::vector<int>& face_ids, const std::vector<int>& faces, Rgb color,
                double opacity) {
  DRAGD3D_CHECK(face_ids.size() == static_cast<size_t>(image.width) * image.height,
                "tint_faces: {} face ids for a {}x{} image", face_ids.size(), image.width, image.height);
  const std::unordered_set<int> set(faces.begin(), faces.end());
  for (int y = 0; y < image.height; ++y)
    for (int x = 0; x < image.width; ++x) {
      const int f = face_ids[static_cast<size_t>(y) * image.width + x];
      if (f >= 0 && set.count(f)) blend(image, x, y, color, opacity);
    }
}

void draw_disc(Image& image, double cx, double cy, double radius, Rgb color, bool outline, double opacity) {
  const double ro = outline ? radius + 1.0 : radius;
  const int x0 = static_cast<int>(std::floor(cx - ro - 1)), x1 = static_cast<int>(std::ceil(cx + ro + 1));
  const int y0 = static_cast<int>(std::floor(cy - ro - 1)), y1 = static_cast<int>(std::ceil(cy + ro + 1));
  for (int y = y0; y <= y1; ++y)
    for (int x = x0; x <= x1; ++x) {
      const double d = std::hypot(x + 0.5 - cx, y + 0.5 - cy);
      if (outline) blend(image, x, y, Rgb{255, 255, 255}, opacity * std::clamp(ro + 0.5 - d, 0.0, 1.0));
      blend(image, x, y, color, opacity * std::clamp(radius + 0.5 - d, 0.0, 1.0));
    }
}

void draw_line(Image& image, double xa, double ya, double xb, double yb, Rgb color, double width) {
  const double len = std::hypot(xb - xa, yb - ya);
  const int x0 = static_cast<int>(std::floor(std::min(xa, xb) - width - 1)),
            x1 = static_cast<int>(std::ceil(std::max(xa, xb) + width + 1));
  const int y0 = static_cast<int>(std::floor(std::min(ya, yb) - width - 1)),
            y1 = static_cast<int>(std::ceil(std::max(ya, yb) + width + 1));
  for (int y = std::max(y0, 0); y <= std::min(y1, image.height - 1); ++y)
    for (int x = std::max(x0, 0); x <= std::min(x1, image.width - 1); ++x) {
      const double px = x + 0.5, py = y + 0.5;
      double t = len > 0 ? ((px - xa) * (xb - xa) + (py - ya) * (yb - ya)) / (len * len) : 0.0;
      t = std::clamp(t, 0.0, 1.0);
      const double d = std::hypot(px - (xa + t * (xb - xa)), py - (ya + t * (yb - ya)));
      blend(image, x, y, color, std::clamp(width / 2 + 0.5 - d, 0.0, 1.0));
    }
}

}  // namespace dragd3d

namespace dragd3d {

std::vector<char> points_visible(const at::Tensor& rast, int view, const Camera& camera,
                                 const std::vector<Eigen::Vector3d>& points, double tolerance) {
  DRAGD3D_CHECK(rast.defined() && rast.dim() == 4 && rast.size(3) == 4 && view >= 0 && view < rast.size(0),
                "points_visible: rast must be [B, H, W, 4] with view < B");
  const at::Tensor r = rast[view].detach().to(at::kCPU, at::kDouble).contiguous();
  const int64_t H = r.size(0), W = r.size(1);
  const double* d = r.data_ptr<double>();
  const Eigen::Matrix4d P = camera.projection(), Vw = camera.view();
  std::vector<char> out(points.size(), 1);
  for (size_t i = 0; i < points.size(); ++i) {
    const Eigen::Vector2d px = project_to_pixel(camera, points[i]);
    const auto x = static_cast<int64_t>(std::floor(px.x())), y = static_cast<int64_t>(std::floor(px.y()));
    if (x < 0 || y < 0 || x >= W || y >= H) continue;
    const double* p = d + 4 * (y * W + x);
    if (p[3] <= 0) continue;  // background
    // Distances along the view axis: the point's from the view matrix, the surface's from its NDC
    // depth z/w through the projection (z_ndc = (A·z_e + B)/(−z_e) ⇒ −z_e = B/(z_ndc + A)).
    const double point_depth = -(Vw * points[i].homogeneous()).z();
    const double surface_depth = P(2, 3) / (p[2] + P(2, 2));
    out[i] = surface_depth >= point_depth * (1.0 - tolerance);
  }
  return out;
}

}  // namespace dragd3d
