// `dragd3d info MESH [--json]`: what a mesh file holds and what is wrong with it: counts,
// bounding box, components, boundary loops, and each problem with its first offending indices.
//
// Exit codes: 0 the mesh is clean; 3 it was read but has problems (non-manifold edges or
// vertices, duplicate or zero-area faces, NaN coordinates, duplicate or unreferenced vertices,
// several components), with one line on stderr naming every problem and its first index;
// 1 the file cannot be read (missing, empty, truncated, corrupt, indices out of range), with
// the usual one-line `dragd3d: error: FILE: ...` (with --json also {"file", "error", "readable":
// false} on stdout). Boundary loops alone are not a problem.
#include <cstdio>
#include <nlohmann/json.hpp>
#include <string>

#include "command.h"
#include "dragd3d/core/error.h"
#include "dragd3d/mesh/mesh_io.h"
#include "dragd3d/mesh/validate.h"

namespace dragd3d::app {
namespace {

constexpr int kExitProblems = 3;

nlohmann::json report_json(const std::string& file, const Mesh& mesh, const MeshReport& r) {
  nlohmann::json problems = nlohmann::json::array();
  for (const auto& p : r.problems)
    problems.push_back({{"id", p.id}, {"message", p.message}, {"count", p.count},
                        {"index_kind", p.index_kind}, {"first", p.first}});
  return {{"file", file},
          {"format", mesh_format_name(mesh.source_format)},
          {"vertices", r.num_vertices},
          {"faces", r.num_faces},
          {"polygons", r.num_polygons},
          {"edges", r.num_edges},
          {"uvs", r.num_uvs},
          {"normals", r.num_normals},
          {"vertex_colours", r.has_colours},
          {"materials", r.num_materials},
          {"groups", r.num_groups},
          {"bounding_box", {{"min", {r.bbox_min[0], r.bbox_min[1], r.bbox_min[2]}},
                            {"max", {r.bbox_max[0], r.bbox_max[1], r.bbox_max[2]}},
                            {"diagonal", r.diagonal}}},
          {"components", r.num_components},
          {"component_faces", r.component_sizes},
          {"boundary_loops", r.num_boundary_loops},
          {"boundary_edges", r.num_boundary_edges},
          {"clean", r.clean()},
          {"problems", problems}};
}

void print_text(const std::string& file, const Mesh& mesh, const MeshReport& r) {
  std::printf("%s (%s)\n", file.c_str(), mesh_format_name(mesh.source_format));
  std::printf("  vertices        %d\n", r.num_vertices);
  std::printf("  faces           %d triangles from %d polygons, %d edges\n", r.num_faces,
              r.num_polygons, r.num_edges);
  std::printf("  uvs             %d\n  normals         %d\n  vertex colours  %s\n", r.num_uvs,
              r.num_normals, r.has_colours ? "yes" : "no");
  std::printf("  materials       %d", r.num_materials);
  for (size_t i = 0; i < mesh.materials.size(); ++i)
    std::printf("%s%s%s%s", i ? ", " : " (", mesh.materials[i].name.c_str(),
                mesh.materials[i].map_Kd.empty() ? "" : (" -> " + mesh.materials[i].map_Kd).c_str(),
                i + 1 == mesh.materials.size() ? ")" : "");
  std::printf("\n  groups          %d\n", r.num_groups);
  std::printf("  bounding box    [%.6g, %.6g, %.6g] .. [%.6g, %.6g, %.6g], diagonal %.6g\n",
              r.bbox_min[0], r.bbox_min[1], r.bbox_min[2], r.bbox_max[0], r.bbox_max[1],
              r.bbox_max[2], r.diagonal);
  std::printf("  components      %d\n", r.num_components);
  std::printf("  boundary loops  %d (%d boundary edges)\n", r.num_boundary_loops, r.num_boundary_edges);
  if (r.clean()) {
    std::printf("  problems        none\n");
    return;
  }
  std::printf("  problems        %zu\n", r.problems.size());
  for (const auto& p : r.problems) std::printf("    - %s\n", p.message.c_str());
}

const Registrar register_info(90, [](CLI::App& parent) {
  struct Args {
    std::string mesh;
    bool json = false;
  };
  auto args = std::make_shared<Args>();
  CLI::App* sub = parent.add_subcommand(
      "info", "Counts, bounding box, components, boundary loops and problems of a mesh file "
              "(exit 0 clean, 3 problems found, 1 unreadable)");
  sub->add_option("MESH", args->mesh, "Mesh file (.obj, .ply, .off, .gltf, .glb)")->required();
  sub->add_flag("--json", args->json, "Print the report as JSON on stdout");
  return std::make_pair(sub, Action([args]() {
    Mesh mesh;
    try {
      mesh = read_mesh(args->mesh);
    } catch (const Error& e) {
      // --json: a script reads stdout, so the error is there too, as an object (and on stderr).
      if (args->json) {
        std::printf("%s\n", nlohmann::json{{"file", args->mesh}, {"error", e.what()}, {"readable", false}}
                                  .dump(2).c_str());
        std::fflush(stdout);
      }
      throw;
    }
    const MeshReport r = validate_mesh(mesh);
    if (args->json)
      std::printf("%s\n", report_json(args->mesh, mesh, r).dump(2).c_str());
    else
      print_text(args->mesh, mesh, r);
    std::fflush(stdout);
    if (r.clean()) return 0;
    std::fprintf(stderr, "dragd3d: %s: %s\n", args->mesh.c_str(), r.summary().c_str());
    return kExitProblems;
  }));
});

}  // namespace
}  // namespace dragd3d::app
