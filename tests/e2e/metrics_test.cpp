// `dragd3d metrics INPUT RESULT [--spec SPEC] [--json]` on meshes written here: a closed mesh
// scaled (volume change s³ − 1 in the JSON), an edit spec's handle reached while a vertex outside
// the region moved (handle error 0, the outside displacement named), the table, and a one-line
// error with exit 1 for mismatched meshes.
#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>

#include "edit_cli_util.h"
#include "support/fixtures.h"
#include "support/mesh_gen.h"

namespace dragd3d {
namespace {

namespace fs = std::filesystem;

void write_obj(const fs::path& p, const Eigen::MatrixXd& V, const Eigen::MatrixXi& F) {
  std::ofstream out(p);
  char buf[128];
  for (Eigen::Index v = 0; v < V.rows(); ++v) {
    std::snprintf(buf, sizeof buf, "v %.17g %.17g %.17g\n", V(v, 0), V(v, 1), V(v, 2));
    out << buf;
  }
  for (Eigen::Index f = 0; f < F.rows(); ++f) out << "f " << F(f, 0) + 1 << ' ' << F(f, 1) + 1 << ' ' << F(f, 2) + 1 << '\n';
}

test::CommandResult metrics(const std::string& args) {
  return test::run_command(test::quote(test::dragd3d_binary()) + " metrics " + args);
}

TEST(MetricsCli, ScaledSphereJson) {
  const fs::path dir = test::temp_dir("metrics-sphere");
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  test::sphere_mesh(2, V, F);
  write_obj(dir / "in.obj", V, F);
  write_obj(dir / "out.obj", V * 2.0, F);
  const auto r = metrics(test::quote(dir / "in.obj") + " " + test::quote(dir / "out.obj") + " --json");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_TRUE(j["volume"]["closed"].get<bool>());
  EXPECT_NEAR(j["volume"]["change"].get<double>(), 7.0, 1e-9);
  EXPECT_NEAR(j["distortion"]["area"]["mean"].get<double>(), 3.0, 1e-9);
  EXPECT_NEAR(j["distortion"]["conformal"]["p95"].get<double>(), 1.0, 1e-9);
  EXPECT_EQ(j["flipped_faces"]["count"], 0);
  EXPECT_EQ(j["self_intersections"]["created"], 0);
  EXPECT_TRUE(j["handle_error"].is_null());

  const auto table = metrics(test::quote(dir / "in.obj") + " " + test::quote(dir / "out.obj"));
  ASSERT_EQ(table.exit_code, 0) << table.out;
  EXPECT_NE(table.out.find("volume change         +700%"), std::string::npos) << table.out;
  EXPECT_NE(table.out.find("self-intersections    before 0, after 0, created 0"), std::string::npos) << table.out;
}

TEST(MetricsCli, SpecHandlesRegionAndOutsideDisplacement) {
  const fs::path dir = test::temp_dir("metrics-spec");
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  test::grid_mesh(4, 4, V, F);
  write_obj(dir / "in.obj", V, F);
  nlohmann::json region = nlohmann::json::array();
  for (Eigen::Index f = 0; f < F.rows(); ++f)
    if ((V(F(f, 0), 0) + V(F(f, 1), 0) + V(F(f, 2), 0)) / 3 < 0.5) region.push_back(f);
  int handle = -1, far = -1;
  (V.rowwise() - Eigen::RowVector3d(0.25, 0.5, 0)).rowwise().squaredNorm().minCoeff(&handle);
  (V.rowwise() - Eigen::RowVector3d(1, 1, 0)).rowwise().squaredNorm().minCoeff(&far);
  const nlohmann::json spec{{"mesh", "in.obj"},
                            {"prior", "none"},
                            {"handles", {{{"vertex", handle}, {"offset", {0, 0, 0.25}}}}},
                            {"region", {{"faces", region}}}};
  std::ofstream(dir / "edit.json") << spec.dump(1);
  Eigen::MatrixXd V1 = V;
  V1(handle, 2) += 0.25;
  V1(far, 2) += 0.125;
  write_obj(dir / "out.obj", V1, F);

  const auto r = metrics(test::quote(dir / "in.obj") + " " + test::quote(dir / "out.obj") + " --spec " +
                         test::quote(dir / "edit.json") + " --json");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["handle_error"]["handles"], 1);
  EXPECT_NEAR(j["handle_error"]["max"].get<double>(), 0.0, 1e-12);
  EXPECT_EQ(j["region_faces"], region.size());
  EXPECT_EQ(j["outside_region"]["moved"], 1);
  EXPECT_EQ(j["outside_region"]["vertex"], far);
  EXPECT_NEAR(j["outside_region"]["max_displacement"].get<double>(), 0.125, 1e-12);
  EXPECT_TRUE(j["volume"]["change"].is_null());  // an open grid
}

TEST(MetricsCli, MismatchedMeshesAndMissingFilesAreOneLineErrors) {
  const fs::path dir = test::temp_dir("metrics-bad");
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  test::grid_mesh(2, 2, V, F);
  write_obj(dir / "in.obj", V, F);
  Eigen::MatrixXd V_more(V.rows() + 1, 3);
  V_more << V, Eigen::RowVector3d(3, 3, 3);
  write_obj(dir / "more.obj", V_more, F);
  const auto check_one_line = [](const test::CommandResult& r, const std::string& expect) {
    EXPECT_EQ(r.exit_code, 1) << r.out;
    EXPECT_EQ(r.out.rfind("dragd3d: error: ", 0), 0u) << r.out;
    EXPECT_EQ(r.out.find('\n'), r.out.size() - 1) << r.out;
    EXPECT_NE(r.out.find(expect), std::string::npos) << r.out;
  };
  check_one_line(metrics(test::quote(dir / "in.obj") + " " + test::quote(dir / "more.obj")), "more.obj: 10 vertices");
  check_one_line(metrics(test::quote(dir / "in.obj") + " " + test::quote(dir / "missing.obj")), "missing.obj");
  std::ofstream(dir / "bad.json") << R"({"mesh": "in.obj", "handles": [{"vertex": 999, "offset": [0, 0, 1]}]})";
  check_one_line(metrics(test::quote(dir / "in.obj") + " " + test::quote(dir / "in.obj") + " --spec " +
                         test::quote(dir / "bad.json")),
                 "handles[0]");
}

}  // namespace
}  // namespace dragd3d
