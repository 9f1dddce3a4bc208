// `dragd3d render MESH [--spec SPEC] [--views front,side,back,top | --turntable N] [--res 512]
// [--out PATH] [--render-backend auto|cpu|tensor]`: renders a mesh from the canonical views (or a turntable) with the differentiable
// renderer and writes a contact sheet (PATH) and one PNG per view (PATH's stem + _<view>.png).
// With an edit specification, the views carry its overlays in the paper's colours: region of
// influence light green, rigidity mask blue (tints), handles red, targets blue (discs, with a
// line from each handle to its target). The mesh is normalised as the specification says (or
// by the bounding-box rule), exactly as an edit renders it.
#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include <c10/core/GradMode.h>

#include "command.h"
#include "dragd3d/core/check.h"
#include "dragd3d/core/interrupt.h"
#include "dragd3d/core/log.h"
#include "dragd3d/deform/edit_spec.h"
#include "dragd3d/mesh/mesh_io.h"
#include "dragd3d/mesh/validate.h"
#include "dragd3d/render/contact_sheet.h"
#include "dragd3d/render/overlay.h"
#include "dragd3d/render/renderer.h"

namespace dragd3d::app {
namespace {

namespace fs = std::filesystem;

struct RenderArgs {
  std::string mesh, spec, views = "front,side,back,top", out, background = "white", render_backend = "auto";
  int turntable = 0, res = 512;
  double ambient = 0.15;
  bool paper_distance = false;
};

struct Overlays {
  std::vector<int> region, rigid;
  std::vector<Eigen::Vector3d> handles, targets;  // normalised frame
};

Overlays overlays_from_spec(const std::string& spec_path, const Mesh& mesh, Normalisation& normalisation) {
  const EditSpec spec = parse_edit_spec(spec_path);
  const ResolvedEdit resolved = resolve_edit_spec(spec, mesh);
  normalisation = resolved.settings.normalisation;
  Overlays o;
  if (spec.region.kind != FaceSelection::Kind::All) o.region = resolved.settings.region_faces;
  o.rigid = resolved.settings.rigid_faces;
  for (size_t i = 0; i < resolved.handle_points.size(); ++i) {
    o.handles.push_back((resolved.handle_points[i] - normalisation.center) * normalisation.scale);
    o.targets.push_back((resolved.settings.handles[i].target - normalisation.center) * normalisation.scale);
  }
  return o;
}

int run_render(const RenderArgs& a) {
  DRAGD3D_CHECK(a.res >= 16 && a.res <= 4096, "--res must be in 16..4096, got {}", a.res);
  DRAGD3D_CHECK(a.background == "white" || a.background == "black", "--background must be white or black, got '{}'",
                a.background);
  const Mesh mesh = read_mesh(a.mesh);
  check_finite_coordinates(mesh, a.mesh);
  Normalisation normalisation = bounding_box_normalisation(mesh.V);
  Overlays ov;
  if (!a.spec.empty()) ov = overlays_from_spec(a.spec, mesh, normalisation);

  std::vector<Camera> cams;
  std::vector<std::string> names;
  if (a.turntable > 0) {
    cams = turntable_views(a.turntable, a.res);
    for (int i = 0; i < a.turntable; ++i) names.push_back(fmt::format("turntable_{:03d}", i));
  } else {
    cams = canonical_views(a.views, a.res);
    std::string item;
    for (char c : a.views + ",") {
      if (c == ',') {
        if (!item.empty()) names.push_back(item);
        item.clear();
      } else {
        item += c;
      }
    }
  }

  // Framed for people: the object fills each tile (the reference's distance 3 shows it small).
  if (!a.paper_distance) {
    std::vector<Eigen::MatrixXd> sets = {apply_normalisation(mesh.V, normalisation)};
    if (!ov.targets.empty()) {
      Eigen::MatrixXd T(static_cast<Eigen::Index>(ov.targets.size()), 3);
      for (size_t i = 0; i < ov.targets.size(); ++i) T.row(static_cast<Eigen::Index>(i)) = ov.targets[i].transpose();
      sets.push_back(T);
    }
    cams = frame_views(cams, sets);
  }
  const RenderMesh rmesh = make_render_mesh(mesh, normalisation);
  RenderOptions opt = preview_options();
  opt.ambient = a.ambient;
  if (a.background == "black") opt.background = {0, 0, 0};
  opt.backend = parse_render_backend(a.render_backend, "--render-backend");
  std::vector<Image> tiles;
  {
    c10::AutoGradMode no_grad(false);
    const RenderResult r = render_full(rmesh, cams, opt);
    const double s = a.res / 512.0;
    for (size_t b = 0; b < cams.size(); ++b) {
      Image img = tensor_to_image(r.image[static_cast<int64_t>(b)]);
      if (!a.spec.empty()) {
        const std::vector<int> ids = face_id_buffer(r.rast, static_cast<int>(b));
        if (!ov.region.empty()) tint_faces(img, ids, ov.region, kRoiColor, 0.45);
        if (!ov.rigid.empty()) tint_faces(img, ids, ov.rigid, kRigidColor, 0.55);
        // Depth-tested: a marker the mesh hides in this view is drawn faded, not over the mesh.
        const std::vector<char> hs = points_visible(r.rast, static_cast<int>(b), cams[b], ov.handles),
                                ts = points_visible(r.rast, static_cast<int>(b), cams[b], ov.targets);
        for (size_t h = 0; h < ov.handles.size(); ++h) {
          const Eigen::Vector2d p = project_to_pixel(cams[b], ov.handles[h]);
          const Eigen::Vector2d q = project_to_pixel(cams[b], ov.targets[h]);
          if (hs[h] || ts[h]) draw_line(img, p.x(), p.y(), q.x(), q.y(), Rgb{70, 70, 200}, std::max(1.0, 2.0 * s));
        }
        for (size_t h = 0; h < ov.handles.size(); ++h) {
          const Eigen::Vector2d q = project_to_pixel(cams[b], ov.targets[h]);
          draw_disc(img, q.x(), q.y(), std::max(2.0, 5.0 * s), kTargetColor, true, ts[h] ? 1.0 : kHiddenMarkerOpacity);
          const Eigen::Vector2d p = project_to_pixel(cams[b], ov.handles[h]);
          draw_disc(img, p.x(), p.y(), std::max(2.0, 5.0 * s), kHandleColor, true, hs[h] ? 1.0 : kHiddenMarkerOpacity);
        }
      }
      tiles.push_back(std::move(img));
    }
  }

  fs::path out = a.out.empty() ? fs::path(fs::path(a.mesh).stem().string() + "_views.png") : fs::path(a.out);
  if (out.extension().empty()) out += ".png";
  const fs::path stem = out.parent_path() / out.stem();
  for (size_t b = 0; b < tiles.size(); ++b) {
    const fs::path p = stem.string() + "_" + names[b] + ".png";
    write_png(p, tiles[b]);
  }
  const int columns = a.turntable > 0 ? std::min(a.turntable, 6) : static_cast<int>(tiles.size());
  write_png(out, contact_sheet(tiles, columns));
  log::info("wrote {} ({} views, {}x{} each) and {}_<view>.png", out.string(), tiles.size(), a.res, a.res,
            stem.string());
  return 0;
}

const Registrar register_render(40, [](CLI::App& parent) {
  auto args = std::make_shared<RenderArgs>();
  CLI::App* sub = parent.add_subcommand(
      "render", "Render a mesh from canonical views or a turntable into a contact sheet and per-view PNGs; "
                "with --spec, draw the edit's handles (red), targets (blue), region (light green) and rigid "
                "faces (blue)");
  sub->add_option("MESH", args->mesh, "Mesh file (.obj, .ply, .off, .gltf, .glb)")->required();
  sub->add_option("--spec", args->spec, "Edit specification whose handles, targets, region and mask to draw");
  auto* views = sub->add_option("--views", args->views, "Comma-separated views: front, side, back, top")
                    ->capture_default_str();
  sub->add_option("--turntable", args->turntable, "N views evenly spaced in azimuth instead of --views")
      ->check(CLI::PositiveNumber)
      ->excludes(views);
  sub->add_option("--res", args->res, "Resolution of each view (pixels)")->capture_default_str();
  sub->add_option("--out", args->out, "Contact sheet path (default: <mesh stem>_views.png)");
  sub->add_option("--background", args->background, "white or black")->capture_default_str();
  sub->add_flag("--paper-distance", args->paper_distance,
                "Cameras at the reference's distance 3 (the training views) instead of framing the object so it "
                "fills each tile");
  sub->add_option("--ambient", args->ambient, "Ambient light added to the point light at the camera")
      ->capture_default_str();
  sub->add_option("--render-backend", args->render_backend,
                  "Render operators after the rasteriser: cpu (the CPU kernels), tensor (the device-generic ATen "
                  "backend a GPU runs) or auto (cpu on the CPU)")
      ->capture_default_str();
  return std::make_pair(sub, Action([args]() {
    InterruptibleScope interruptible;  // Ctrl-C between render passes: exit 130, nothing half-written
    return run_render(*args);
  }));
});

}  // namespace
}  // namespace dragd3d::app
