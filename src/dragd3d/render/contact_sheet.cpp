#include "dragd3d/render/contact_sheet.h"

#include <ATen/ATen.h>
#include <c10/core/GradMode.h>

#include <algorithm>

#include "dragd3d/core/check.h"

namespace dragd3d {

Image contact_sheet(const std::vector<Image>& tiles, int columns, Rgb background, int gap) {
  DRAGD3D_CHECK(!tiles.empty(), "contact_sheet: no images");
  DRAGD3D_CHECK(columns > 0 && gap >= 0, "contact_sheet: columns must be positive and gap >= 0");
  const int w = tiles[0].width, h = tiles[0].height, c = tiles[0].channels;
  for (size_t i = 1; i < tiles.size(); ++i)
    DRAGD3D_CHECK(tiles[i].width == w && tiles[i].height == h && tiles[i].channels == c,
                  "contact_sheet: image {} is {}x{}x{}, image 0 is {}x{}x{}", i, tiles[i].width, tiles[i].height,
                  tiles[i].channels, w, h, c);
  const int n = static_cast<int>(tiles.size());
  const int cols = std::min(columns, n), rows = (n + cols - 1) / cols;
  Image sheet(cols * w + (cols + 1) * gap, rows * h + (rows + 1) * gap, c, 255);
  const std::uint8_t bg[4] = {background.r, background.g, background.b, 255};
  for (int y = 0; y < sheet.height; ++y)
    for (int x = 0; x < sheet.width; ++x)
      for (int k = 0; k < c; ++k) sheet.at(x, y)[k] = c >= 3 ? bg[k] : bg[0];
  for (int i = 0; i < n; ++i) {
    const int ox = gap + (i % cols) * (w + gap), oy = gap + (i / cols) * (h + gap);
    for (int y = 0; y < h; ++y)
      std::copy(tiles[static_cast<size_t>(i)].at(0, y), tiles[static_cast<size_t>(i)].at(0, y) + w * c,
                sheet.at(ox, oy + y));
  }
  return sheet;
}

std::vector<Image> render_images(const RenderMesh& mesh, const std::vector<Camera>& cameras,
                                 const RenderOptions& options) {
  c10::AutoGradMode no_grad(false);
  const at::Tensor img = render(mesh, cameras, options);
  std::vector<Image> out;
  for (int64_t b = 0; b < img.size(0); ++b) out.push_back(tensor_to_image(img[b]));
  return out;
}

RenderOptions preview_options() {
  RenderOptions o;
  o.background = {1, 1, 1};
  o.ambient = 0.15;
  return o;
}

Image before_after_sheet(const RenderMesh& before, const RenderMesh& after, const std::string& views, int resolution,
                         const RenderOptions& options) {
  const std::vector<Camera> cams = canonical_views(views, resolution);
  std::vector<Image> tiles = render_images(before, cams, options);
  const std::vector<Image> b = render_images(after, cams, options);
  tiles.insert(tiles.end(), b.begin(), b.end());
  return contact_sheet(tiles, static_cast<int>(cams.size()), Rgb{255, 255, 255});
}

}  // namespace dragd3d
