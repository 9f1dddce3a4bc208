// `dragd3d arap SPEC` on the chair edit: the same outputs as `dragd3d edit` (mesh in the input's
// format with its UVs and materials, spec.resolved.json, log.jsonl), controls at their targets,
// every vertex outside the region (and on its fixed boundary) bit-identical to the input.
#include <gtest/gtest.h>

#include <fstream>
#include <nlohmann/json.hpp>

#include "dragd3d/mesh/mesh_io.h"
#include "edit_cli_util.h"
#include "support/fixtures.h"

namespace dragd3d {
namespace {

namespace fs = std::filesystem;


TEST(ArapCli, ChairEditKeepsOutsideBitsAndReachesTargets) {
  const fs::path spec = test::shared_dir().empty() ? fs::path() : test::shared_dir() / "cases/chair/edit.json";
  DRAGD3D_REQUIRE_DATA(spec, "the chair case");
  const fs::path out = test::temp_dir("arap-chair") / "out";
  for (const char* method : {"sre_arap", "arap"}) {
    SCOPED_TRACE(method);
    const auto r = test::run_command(test::quote(test::dragd3d_binary()) + " arap " + test::quote(spec) + " --method " + method +
                                     " --out " + test::quote(out));
    ASSERT_EQ(r.exit_code, 0) << r.out;
    ASSERT_TRUE(fs::exists(out / "mesh.obj"));
    ASSERT_TRUE(fs::exists(out / "spec.resolved.json"));
    ASSERT_TRUE(fs::exists(out / "log.jsonl"));
    std::ifstream log(out / "log.jsonl");
    const auto line = nlohmann::json::parse(log);
    EXPECT_LE(line["max_control_error"].get<double>(), 1e-6);
    EXPECT_EQ(line["method"], method);
    std::cout << method << ": max handle error " << line["max_handle_error_pct"] << "% of the diagonal, "
              << line["ms"] << " ms\n";

    const Mesh in = read_mesh(test::shared_dir() / "cases/chair/mesh.obj");
    const Mesh res = read_mesh(out / "mesh.obj");
    ASSERT_EQ(res.num_vertices(), in.num_vertices());
    EXPECT_EQ(res.F, in.F);
    EXPECT_EQ(res.FUV, in.FUV);
    EXPECT_EQ(res.UV, in.UV);
    EXPECT_EQ(res.face_material, in.face_material);
    ASSERT_EQ(res.materials.size(), 1u);
    EXPECT_EQ(res.materials[0].map_Kd, "albedo.png");

    std::ifstream sf(spec);
    const auto js = nlohmann::json::parse(sf);
    std::vector<char> in_roi(static_cast<size_t>(in.num_faces()), 0);
    for (int f : js["region"]["faces"]) in_roi[static_cast<size_t>(f)] = 1;
    std::vector<char> outside(static_cast<size_t>(in.num_vertices()), 0);
    for (int f = 0; f < in.num_faces(); ++f)
      if (!in_roi[static_cast<size_t>(f)])
        for (int k = 0; k < 3; ++k) outside[static_cast<size_t>(in.F(f, k))] = 1;
    int moved = 0;
    for (int v = 0; v < in.num_vertices(); ++v) {
      if (outside[static_cast<size_t>(v)]) {
        for (int c = 0; c < 3; ++c) ASSERT_EQ(res.V(v, c), in.V(v, c)) << "vertex " << v;
      } else {
        moved += (res.V.row(v) - in.V.row(v)).norm() > 0;
      }
    }
    EXPECT_GT(moved, 0);
    for (int v : line["control_vertices"]) EXPECT_FALSE(outside[static_cast<size_t>(v)]);
  }
  fs::remove_all(out.parent_path());
}

TEST(ArapCli, MissingSpecIsOneLineError) {
  const auto r = test::run_command(test::quote(test::dragd3d_binary()) + " arap /nonexistent/spec.json");
  EXPECT_EQ(r.exit_code, 1) << r.out;
  EXPECT_EQ(r.out.rfind("dragd3d: error: ", 0), 0u) << r.out;
  EXPECT_EQ(r.out.find('\n'), r.out.size() - 1) << r.out;
}

}  // namespace
}  // namespace dragd3d
