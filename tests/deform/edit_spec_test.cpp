// The edit specification: the chair specs as they stand, screen-handle resolution (DESIGN §1.7),
// strictness (unknown keys, non-finite numbers, bad indices), the resolved specification's round
// trip, and the JSON Schema's key sets against the parser's.
#include "dragd3d/deform/edit_spec.h"

#include <gtest/gtest.h>

#include "dragd3d/core/error.h"

#include <fstream>
#include <set>
#include <sstream>

#include "dragd3d/mesh/mesh_io.h"
#include "support/fixtures.h"
#include "support/mesh_gen.h"

namespace dragd3d {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

fs::path chair_dir() { return test::shared_dir().empty() ? fs::path() : test::shared_dir() / "cases" / "chair"; }

// A spec file beside a small grid mesh written as OFF, for error tests.
struct GridCase {
  fs::path dir = test::temp_dir("edit-spec");
  GridCase() {
    std::ofstream off(dir / "grid.off");
    Eigen::MatrixXd V;
    Eigen::MatrixXi F;
    test::grid_mesh(4, 4, V, F);
    off << "OFF\n" << V.rows() << " " << F.rows() << " 0\n";
    for (int i = 0; i < V.rows(); ++i) off << V(i, 0) << " " << V(i, 1) << " " << V(i, 2) << "\n";
    for (int i = 0; i < F.rows(); ++i) off << "3 " << F(i, 0) << " " << F(i, 1) << " " << F(i, 2) << "\n";
  }
  std::string error_of(const std::string& text) const {
    try {
      const EditSpec s = parse_edit_spec_text(text, dir, "t.json");
      resolve_edit_spec(s, read_mesh(s.mesh));
    } catch (const InvalidInput& e) {
      return e.what();
    }
    return "";
  }
};

TEST(EditSpec, DefaultsOnMinimalSpec) {
  GridCase g;
  const EditSpec s = parse_edit_spec_text(R"({"mesh": "grid.off", "handles": [{"vertex": 12, "offset": [0, 0, 0.1]}]})",
                                          g.dir, "t.json");
  EXPECT_EQ(s.iterations, 2000);
  EXPECT_EQ(s.prior, "dds");
  EXPECT_EQ(s.model, "stabilityai/stable-diffusion-2-1-base");
  EXPECT_EQ(s.device, "cpu");
  EXPECT_EQ(s.mode, DeformMode::Default);
  EXPECT_EQ(s.boundary, BoundaryMode::Soft);
  EXPECT_EQ(s.reg_norm, RegNorm::L2);
  EXPECT_EQ(s.region.kind, FaceSelection::Kind::All);
  EXPECT_EQ(s.weight_user, 50);
  EXPECT_EQ(s.weight_boundary, 100);
  EXPECT_EQ(s.learning_rate, 0.005);
  EXPECT_EQ(s.render_backend, "auto");
  EXPECT_EQ(s.rasterizer, "auto");
  EXPECT_EQ(s.output, (g.dir / "out" / "t").lexically_normal());
  const ResolvedEdit r = resolve_edit_spec(s, read_mesh(s.mesh));
  ASSERT_EQ(r.handles.size(), 1u);
  EXPECT_NEAR((r.handles[0].target - r.handle_points[0] - Eigen::Vector3d(0, 0, 0.1)).norm(), 0, 1e-15);
  EXPECT_EQ(r.settings.region_faces.size(), 32u);
}

TEST(EditSpec, LrDecayDefaultFollowsOptimiserAndPrior) {
  GridCase g;
  const auto parse = [&](const std::string& extra) {
    return parse_edit_spec_text(R"({"mesh": "grid.off", "handles": [{"vertex": 12, "offset": [0, 0, 0.1]}])" + extra + "}",
                                g.dir, "t.json");
  };
  EXPECT_EQ(parse("").lr_decay, 0.0002);                                        // dds: the released schedule
  EXPECT_EQ(parse(R"(, "prior": "none")").lr_decay, 0.0001);                    // geometry-only adan_prox
  EXPECT_EQ(parse(R"(, "prior": "none", "optimiser": "adan")").lr_decay, 0.0002);
  EXPECT_EQ(parse(R"(, "prior": "sds")").lr_decay, 0.0002);
  EXPECT_EQ(parse(R"(, "weights": {"prior": 0})").lr_decay, 0.0001);  // a zero prior weight is geometry-only
  EXPECT_EQ(parse(R"(, "prior": "none", "lr_decay": 0.0003)").lr_decay, 0.0003);  // given: kept
  // spec.resolved.json records the value, so a resolved spec repeats it whatever the defaults.
  const EditSpec s = parse(R"(, "prior": "none")");
  EXPECT_EQ(resolved_spec_json(s, resolve_edit_spec(s, read_mesh(s.mesh)))["lr_decay"], 0.0001);
}

TEST(EditSpec, ChairSpecsAreValidAndScreenHandlesResolve) {
  DRAGD3D_REQUIRE_DATA(chair_dir() / "edit_screen.json", "chair case");
  const EditSpec a = parse_edit_spec(chair_dir() / "edit.json");
  const EditSpec b = parse_edit_spec(chair_dir() / "edit_screen.json");
  const Mesh mesh = read_mesh(a.mesh);
  const ResolvedEdit ra = resolve_edit_spec(a, mesh), rb = resolve_edit_spec(b, mesh);
  ASSERT_EQ(ra.handles.size(), 2u);
  ASSERT_EQ(rb.handles.size(), 2u);
  EXPECT_EQ(ra.settings.region_faces.size(), 2349u);
  const double diag = bounding_box_diagonal(mesh.V);
  const int expected[2] = {4897, 3921};
  for (int i = 0; i < 2; ++i) {
    EXPECT_EQ(rb.handles[i].face, expected[i]);
    EXPECT_EQ(ra.handles[i].face, expected[i]);
    const double db = (rb.handles[i].barycentric - ra.handles[i].barycentric).cwiseAbs().maxCoeff();
    const double dt = (rb.handles[i].target - ra.handles[i].target).norm() / diag;
    std::printf("[chair] screen handle %d: face %d, |Δbarycentric| %.3g, |Δtarget|/diag %.3g\n", i, rb.handles[i].face,
                db, dt);
    EXPECT_LT(db, 1e-3);
    EXPECT_LT(dt, 1e-4);
  }
}

TEST(EditSpec, ResolvedSpecRoundTrips) {
  DRAGD3D_REQUIRE_DATA(chair_dir() / "edit_screen.json", "chair case");
  EditSpec s = parse_edit_spec(chair_dir() / "edit_screen.json");
  s.prior = "none";
  const Mesh mesh = read_mesh(s.mesh);
  const ResolvedEdit r = resolve_edit_spec(s, mesh);
  const json j = resolved_spec_json(s, r);
  EXPECT_EQ(j["handles"][0]["resolved_from"]["screen"], json::array({208.0, 117.0}));
  const EditSpec s2 = parse_edit_spec_text(j.dump(1), "/", "spec.resolved.json");
  const ResolvedEdit r2 = resolve_edit_spec(s2, mesh);
  EXPECT_EQ(resolved_spec_json(s2, r2).dump(), j.dump());
  for (size_t i = 0; i < r.handles.size(); ++i) {
    EXPECT_EQ(r2.settings.handles[i].face, r.settings.handles[i].face);
    EXPECT_EQ(r2.settings.handles[i].barycentric, r.settings.handles[i].barycentric);
    EXPECT_EQ(r2.settings.handles[i].target, r.settings.handles[i].target);
  }
  EXPECT_EQ(r2.settings.normalisation.scale, r.settings.normalisation.scale);
  EXPECT_EQ(r2.settings.region_faces, r.settings.region_faces);
}

TEST(EditSpec, ErrorsNameTheField) {
  GridCase g;
  const std::string head = R"({"mesh": "grid.off", )";
  auto err = [&](const std::string& rest) { return g.error_of(head + rest); };
  const std::string ok = R"("handles": [{"vertex": 12, "offset": [0, 0, 0.1]}])";
  EXPECT_EQ(err(ok + "}"), "");
  EXPECT_NE(err(ok + R"(, "iteration": 5})").find("t.json: iteration: unknown key"), std::string::npos);
  EXPECT_NE(err(R"("handles": [{"vertex": 12, "ofset": [0, 0, 0.1]}]})").find("handles[0].ofset: unknown key"),
            std::string::npos);
  EXPECT_NE(err(ok + R"(, "weights": {"A": 1}})").find("weights.A: unknown key"), std::string::npos);
  EXPECT_NE(err(ok + R"(, "reference_view": {"fov": 50}})").find("reference_view.fov: unknown key"), std::string::npos);
  EXPECT_NE(err(R"("handles": [{"vertex": 25, "offset": [0, 0, 0.1]}]})").find("handles[0].vertex = 25 is out of range"),
            std::string::npos);
  EXPECT_NE(err(R"("handles": [{"face": 3, "barycentric": [0.5, 0.2, 0.2], "offset": [0, 0, 0.1]}]})")
                .find("handles[0].barycentric"),
            std::string::npos);
  EXPECT_NE(err(R"("handles": [{"vertex": 12, "target": [NaN, 0, 0]}]})").find("handles[0].target[0] = NaN"),
            std::string::npos)
      << err(R"("handles": [{"vertex": 12, "target": [NaN, 0, 0]}]})");
  EXPECT_NE(err(R"("handles": [{"vertex": 12, "target": [0, -Infinity, 0]}]})").find("handles[0].target[1]"),
            std::string::npos);
  EXPECT_NE(err(ok + R"(, "region": {"faces": []}})").find("region selects no faces"), std::string::npos);
  EXPECT_NE(err(ok + R"(, "region": {"faces": [0, 1]}})").find("handles[0].vertex = 12 is not on any face"),
            std::string::npos);
  EXPECT_NE(err(ok + R"(, "region": {"faces": [99]}})").find("region.faces[0] = 99 is out of range"), std::string::npos);
  EXPECT_NE(err(ok + R"(, "iterations": 0})").find("iterations = 0 must be positive"), std::string::npos);
  EXPECT_NE(err(ok + R"(, "mode": "bend"})").find("mode = \"bend\""), std::string::npos);
  EXPECT_NE(err(ok + R"(, "render_backend": "gpu"})").find("render_backend = \"gpu\": expected \"auto\", \"cpu\" or \"tensor\""),
            std::string::npos);
  EXPECT_NE(err(ok + R"(, "rasterizer": "opengl"})").find("rasterizer = \"opengl\""), std::string::npos);
  EXPECT_EQ(err(ok + R"(, "render_backend": "tensor", "rasterizer": "cpu"})"), "");
  EXPECT_NE(g.error_of(R"({"mesh": "nope.off", )" + ok + "}").find("mesh = \"nope.off\": file not found"),
            std::string::npos);
  EXPECT_NE(err(R"("handles": [{"vertex": 12, "offset": [0, 0, 0.1], "source_position": [9, 9, 9]}]})")
                .find("handles[0].source_position"),
            std::string::npos);
  EXPECT_NE(err(R"("handles": [{"vertex": 12}]})").find("handles[0] must have exactly one of \"target\""),
            std::string::npos);
  EXPECT_NE(err(R"("handles": []})").find("handles must be a non-empty array"), std::string::npos);
  EXPECT_NE(err(ok + ", ").find("not valid JSON"), std::string::npos);
  // Messages are one line.
  EXPECT_EQ(err(ok + R"(, "iteration": 5})").find('\n'), std::string::npos);
}

TEST(EditSpec, SelectionsPickFaces) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  test::grid_mesh(2, 2, V, F);  // 9 vertices, 8 faces
  FaceSelection v;
  v.kind = FaceSelection::Kind::Vertices;
  v.indices = {0, 1, 3, 4};
  EXPECT_EQ(select_faces(v, V, F, "region").size(), 2u);
  FaceSelection s;
  s.kind = FaceSelection::Kind::Sphere;
  s.center = Eigen::Vector3d(0, 0, 0);
  s.radius = 0.1;
  const auto picked = select_faces(s, V, F, "region");
  for (int f : picked) EXPECT_TRUE(F(f, 0) == 0 || F(f, 1) == 0 || F(f, 2) == 0);
  EXPECT_GE(picked.size(), 1u);
}

// Collects the property names of each object of the JSON Schema under the parser's key-set names.
void collect(const json& schema, const json& node, const std::string& name, std::map<std::string, std::set<std::string>>& out) {
  const json* n = &node;
  if (n->contains("$ref")) {
    const std::string ref = (*n)["$ref"];
    n = &schema["$defs"][ref.substr(ref.rfind('/') + 1)];
  }
  if (n->contains("properties")) {
    for (const auto& [k, v] : (*n)["properties"].items()) {
      out[name].insert(k);
      const std::string child = name.empty() ? k : name + "." + k;
      if (v.contains("items")) collect(schema, v["items"], child + "[]", out);
      collect(schema, v, child, out);
    }
  }
  for (const char* alt : {"oneOf", "anyOf"})
    if (n->contains(alt))
      for (const auto& v : (*n)[alt]) collect(schema, v, name, out);
}

TEST(EditSpec, SchemaKeySetsMatchTheParser) {
  const fs::path path = test::source_dir() / "schema" / "edit_spec.schema.json";
  std::ifstream in(path);
  ASSERT_TRUE(in.good()) << path;
  const json schema = json::parse(in);
  EXPECT_EQ(schema.value("additionalProperties", true), false);
  std::map<std::string, std::set<std::string>> got;
  collect(schema, schema, "", got);
  for (const auto& [object, keys] : edit_spec_key_sets()) {
    const std::set<std::string> want(keys.begin(), keys.end());
    EXPECT_EQ(got[object], want) << "schema object '" << object << "'";
  }
}

TEST(EditSpec, ExamplesAndChairSpecsUseOnlySchemaKeys) {
  // Every example parses, and the chair specs too (the parser rejects keys outside the key sets
  // that the schema test above ties to the schema). The parser also checks that the mesh exists,
  // so the examples need the CGAL meshes that scripts/setup.sh extracts.
  if (!chair_dir().empty()) {
    EXPECT_NO_THROW(parse_edit_spec(chair_dir() / "edit.json"));
    EXPECT_NO_THROW(parse_edit_spec(chair_dir() / "edit_screen.json"));
  }
  DRAGD3D_REQUIRE_DATA(test::cgal_mesh_dir(), "the CGAL demo meshes the examples read");
  const fs::path ex = test::source_dir() / "examples";
  int count = 0;
  for (const auto& e : fs::directory_iterator(ex)) {
    if (e.path().extension() != ".json") continue;
    std::ifstream in(e.path());
    const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    if (text.find("batch_manifest.schema.json") != std::string::npos) continue;  // a batch manifest (e2e batch_test)
    EXPECT_NO_THROW(parse_edit_spec(e.path())) << e.path();
    ++count;
  }
  EXPECT_GE(count, 3);
}

}  // namespace
}  // namespace dragd3d
