// `dragd3d edit` (and `arap`, `metrics`, `render`) on the meshes and specifications a new user
// brings (issue 38): non-finite coordinates, duplicate faces and fins, an output folder that is
// the input's own, triangle soups (--weld), normals of the written mesh, warnings a spec deserves
// (same point with two targets, a rigidity mask outside the region, a separate part of the mesh
// wholly inside the region), a spec for another mesh in `metrics`, and the CLI's polish.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <chrono>
#include <cmath>
#include <fmt/format.h>
#include <fstream>
#include <nlohmann/json.hpp>
#include <regex>

#include "dragd3d/mesh/mesh_io.h"
#include "edit_cli_util.h"
#include "support/fixtures.h"
#include "support/mesh_gen.h"

namespace dragd3d {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using test::edit;
using test::quote;
using test::read_text;

test::CommandResult run(const std::string& args) { return test::run_command(quote(test::dragd3d_binary()) + " " + args); }

// `dragd3d ARGS REDIRECTIONS` in a subshell, so that its redirections apply before run_command's 2>&1
// (built by appending: GCC 12 warns falsely, -Wrestrict, on "(" + std::string).
test::CommandResult run_redirected(const std::string& args, const std::string& redirections) {
  std::string line = "(";
  line += quote(test::dragd3d_binary());
  line += " " + args + " " + redirections + ")";
  return test::run_command(line);
}

void write(const fs::path& p, const std::string& s) { std::ofstream(p, std::ios::binary) << s; }

int lines(const std::string& s) { return static_cast<int>(std::count(s.begin(), s.end(), '\n')); }

// A 2×2 grid of squares (9 vertices, 8 triangles) as OFF text, with optional extra faces.
std::string grid_off(const std::string& nan_coordinate = "0", const std::string& extra_vertices = "",
                     const std::string& extra_faces = "", int extra_v = 0, int extra_f = 0) {
  std::string s = "OFF\n" + std::to_string(9 + extra_v) + " " + std::to_string(8 + extra_f) + " 0\n";
  for (int y = 0; y < 3; ++y)
    for (int x = 0; x < 3; ++x)
      s += std::to_string(x * 0.5) + " " + std::to_string(y * 0.5) + " " + (x == 1 && y == 2 ? nan_coordinate : "0") + "\n";
  s += extra_vertices;
  for (int y = 0; y < 2; ++y)
    for (int x = 0; x < 2; ++x) {
      const int a = 3 * y + x;
      s += "3 " + std::to_string(a) + " " + std::to_string(a + 1) + " " + std::to_string(a + 4) + "\n3 " +
           std::to_string(a) + " " + std::to_string(a + 4) + " " + std::to_string(a + 3) + "\n";
    }
  return s + extra_faces;
}

class EditInput : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = test::temp_dir(std::string("edit-input-") + ::testing::UnitTest::GetInstance()->current_test_info()->name());
  }
  fs::path spec(const std::string& mesh, const std::string& rest = "",
                const std::string& handles = R"([{"vertex": 4, "offset": [0, 0, 0.1]}])", int iterations = 20) {
    const fs::path p = dir_ / "spec.json";
    write(p, R"({"mesh": ")" + mesh + R"(", "handles": )" + handles + R"(, "prior": "none", "iterations": )" +
                 std::to_string(iterations) + rest + "}");
    return p;
  }
  fs::path dir_;
};

// ---- row 3: NaN and infinite coordinates -----------------------------------------------------

TEST_F(EditInput, NonFiniteCoordinatesAreRefusedNamingTheFileAndVertexBeforeAnyWork) {
  for (const char* bad : {"nan", "inf", "-inf"}) {
    write(dir_ / "bad.off", grid_off(bad));
    const fs::path s = spec("bad.off");
    const std::string expect = "bad.off: NaN or infinite coordinate at 1 vertex (first: 7 = (";
    for (const std::string cmd : {"edit", "arap"}) {
      const auto r = run(cmd + " " + quote(s) + " --out " + quote(dir_ / "out"));
      EXPECT_EQ(r.exit_code, 1) << cmd << ": " << r.out;
      EXPECT_EQ(r.out.rfind("dragd3d: error: ", 0), 0u) << cmd << ": " << r.out;
      EXPECT_EQ(lines(r.out), 1) << cmd << ": " << r.out;
      EXPECT_NE(r.out.find(expect), std::string::npos) << cmd << ": " << r.out;
      EXPECT_FALSE(fs::exists(dir_ / "out")) << cmd;
    }
    const auto rr = run("render " + quote(dir_ / "bad.off") + " --out " + quote(dir_ / "v.png"));
    EXPECT_EQ(rr.exit_code, 1) << rr.out;
    EXPECT_NE(rr.out.find(expect), std::string::npos) << rr.out;
    write(dir_ / "good.off", grid_off());
    const auto rm = run("metrics " + quote(dir_ / "good.off") + " " + quote(dir_ / "bad.off"));
    EXPECT_EQ(rm.exit_code, 1) << rm.out;
    EXPECT_NE(rm.out.find(expect), std::string::npos) << rm.out;
  }
}

// ---- row 4: duplicate faces (refused, as `arap`) and fins (a warning) -------------------------

TEST_F(EditInput, DuplicateFacesAreRefusedByEditAsByArap) {
  write(dir_ / "dup.off", grid_off("0", "", "3 4 0 1\n", 0, 1));  // face 8 repeats face 0
  const fs::path s = spec("dup.off");
  for (const std::string cmd : {"edit", "arap"}) {
    const auto r = run(cmd + " " + quote(s) + " --out " + quote(dir_ / "out"));
    EXPECT_EQ(r.exit_code, 1) << cmd << ": " << r.out;
    EXPECT_EQ(lines(r.out), 1) << cmd << ": " << r.out;
    EXPECT_NE(r.out.find("dup.off: 1 duplicate face (first: face 8 repeats face 0"), std::string::npos)
        << cmd << ": " << r.out;
    EXPECT_FALSE(fs::exists(dir_ / "out")) << cmd;
  }
}

TEST_F(EditInput, ANonManifoldEdgeIsAWarningForEditAndRefusedByArapInItsRegion) {
  // A fin on the edge 0-4 (vertex 9 above the grid).
  write(dir_ / "fin.off", grid_off("0", "0.25 0.25 0.5\n", "3 0 4 9\n", 1, 1));
  const fs::path s = spec("fin.off");
  const auto r = edit(quote(s) + " --out " + quote(dir_ / "out") + " -q");
  EXPECT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(r.out.find("fin.off: 1 edges have three or more faces (the edge 0-4 first)"), std::string::npos) << r.out;
  EXPECT_TRUE(fs::exists(dir_ / "out" / "fin.off"));
  const auto a = run("arap " + quote(s) + " --out " + quote(dir_ / "arap"));
  EXPECT_EQ(a.exit_code, 1) << a.out;
  EXPECT_NE(a.out.find("not an oriented manifold"), std::string::npos) << a.out;
}

// ---- row 8: an output folder that would overwrite the input ------------------------------------

TEST_F(EditInput, AnOutputFolderThatIsTheMeshsOwnIsRefusedBeforeTheFirstIteration) {
  write(dir_ / "grid.off", grid_off());
  // 10^5 iterations: a refusal after the loop (as before this check) takes far longer than one before it.
  const fs::path s = spec("grid.off", "", R"([{"vertex": 4, "offset": [0, 0, 0.1]}])", 100000);
  const auto start = std::chrono::steady_clock::now();
  for (const std::string cmd : {"edit", "arap"}) {
    const auto r = run(cmd + " " + quote(s) + " --out " + quote(dir_));
    EXPECT_EQ(r.exit_code, 1) << cmd << ": " << r.out;
    EXPECT_EQ(lines(r.out), 1) << cmd << ": " << r.out;
    EXPECT_NE(r.out.find("writing grid.off there would overwrite the input mesh; choose another output folder"),
              std::string::npos)
        << cmd << ": " << r.out;
  }
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count(), 60.0);
  for (const char* f : {"log.jsonl", "spec.resolved.json", "report.html", "before.png"})
    EXPECT_FALSE(fs::exists(dir_ / f)) << f;
  EXPECT_EQ(read_text(dir_ / "grid.off"), grid_off());
}

// ---- row 5: triangle soups --------------------------------------------------------------------

// The 2×2 grid as a soup: each of the 8 triangles with its own 3 vertices (24 vertices).
std::string soup_off() {
  Eigen::MatrixXd V(9, 3);
  for (int y = 0; y < 3; ++y)
    for (int x = 0; x < 3; ++x) V.row(3 * y + x) << x * 0.5, y * 0.5, 0;
  std::vector<std::array<int, 3>> F;
  for (int y = 0; y < 2; ++y)
    for (int x = 0; x < 2; ++x) {
      const int a = 3 * y + x;
      F.push_back({a, a + 1, a + 4});
      F.push_back({a, a + 4, a + 3});
    }
  std::string s = "OFF\n24 8 0\n";
  for (const auto& f : F)
    for (int v : f) s += fmt::format("{} {} {}\n", V(v, 0), V(v, 1), V(v, 2));
  for (int f = 0; f < 8; ++f) s += fmt::format("3 {} {} {}\n", 3 * f, 3 * f + 1, 3 * f + 2);
  return s;
}

TEST_F(EditInput, ATriangleSoupIsWeldedWithAWarningAndKeepsTheFilesVertices) {
  write(dir_ / "soup.off", soup_off());
  // Vertex 2 is the grid's centre (face 0's third corner); it coincides with 5 other soup vertices.
  const fs::path s = spec("soup.off", "", R"([{"vertex": 2, "offset": [0, 0, 0.2]}])", 300);
  const auto r = edit(quote(s) + " --out " + quote(dir_ / "auto") + " -q");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(r.out.find("soup.off: welded 15 coincident vertices (within 1e-06 of the bounding-box diagonal): 8 "
                       "connected components become 1"),
            std::string::npos)
      << r.out;
  EXPECT_NE(r.out.find("--no-weld"), std::string::npos) << r.out;
  EXPECT_EQ(r.out.find("without a handle"), std::string::npos) << r.out;  // nothing left behind
  const Mesh in = read_mesh(dir_ / "soup.off"), out = read_mesh(dir_ / "auto" / "soup.off");
  ASSERT_EQ(out.num_vertices(), 24);
  EXPECT_EQ(out.F, in.F);  // the file's faces, in its order
  // Coincident vertices stay coincident (the soup stays closed) and the centre's six copies moved.
  for (int i = 0; i < 24; ++i)
    for (int j = 0; j < i; ++j)
      if ((in.V.row(i) - in.V.row(j)).norm() < 1e-12) {
        EXPECT_EQ(out.V.row(i), out.V.row(j)) << i << " " << j;
      }
  int moved_centre = 0;
  for (int i = 0; i < 24; ++i)
    if ((in.V.row(i) - Eigen::RowVector3d(0.5, 0.5, 0)).norm() < 1e-12) moved_centre += out.V(i, 2) > 0.1;
  EXPECT_EQ(moved_centre, 6);
  const json resolved = json::parse(read_text(dir_ / "auto" / "spec.resolved.json"));
  EXPECT_EQ(resolved["weld"], 1e-6);

  // --no-weld: as before, one triangle moves and the rest are left with a warning.
  const auto n = edit(quote(s) + " --out " + quote(dir_ / "none") + " -q --no-weld");
  ASSERT_EQ(n.exit_code, 0) << n.out;
  EXPECT_EQ(n.out.find("welded"), std::string::npos) << n.out;
  EXPECT_NE(n.out.find("7 connected component(s) without a handle"), std::string::npos) << n.out;
  EXPECT_EQ(json::parse(read_text(dir_ / "none" / "spec.resolved.json"))["weld"], false);

  // --weld EPS on a mesh that is not a soup by the rule: welded as asked, no warning.
  write(dir_ / "two.off", "OFF\n7 4 0\n0 0 0\n1 0 0\n0 1 0\n1 1 0\n1 0 0\n2 0 0\n2 1 0\n"
                          "3 0 1 2\n3 1 3 2\n3 4 5 3\n3 5 6 3\n");  // two strips meeting along a seam
  const fs::path s2 = spec("two.off", "", R"([{"vertex": 3, "offset": [0, 0, 0.2]}])");
  const auto w = edit(quote(s2) + " --out " + quote(dir_ / "weld") + " -q --weld 1e-4");
  ASSERT_EQ(w.exit_code, 0) << w.out;
  EXPECT_EQ(w.out.find("welded"), std::string::npos) << w.out;  // an info line, -q hides it
  EXPECT_EQ(json::parse(read_text(dir_ / "weld" / "spec.resolved.json"))["weld"], 1e-4);
  const Mesh t = read_mesh(dir_ / "weld" / "two.off");
  EXPECT_EQ(t.V.row(1), t.V.row(4));  // welded across the seam: they moved together
  // A vertex welded onto one only within the tolerance keeps its own offset from it: a triangle
  // beside the grid whose vertex 9 is 1e-7 from the grid's corner 8 (welded at 1e-4).
  write(dir_ / "near.off", grid_off("0", "1 1.0000001 0\n1.5 1 0\n1.5 1.5 0\n", "3 9 10 11\n", 3, 1));
  const fs::path s3 = spec("near.off", R"(, "region": {"faces": [0, 1, 2, 3, 4, 5, 6, 7]})", R"([{"vertex": 4, "offset": [0, 0, 0.1]}])", 100);
  const auto nr = edit(quote(s3) + " --out " + quote(dir_ / "near") + " -q --weld 1e-4");
  ASSERT_EQ(nr.exit_code, 0) << nr.out;
  const Mesh near_in = read_mesh(dir_ / "near.off"), near = read_mesh(dir_ / "near" / "near.off");
  EXPECT_GT(near.V(4, 2), 0.01);  // the handle moved
  EXPECT_LT((near.V.row(9) - near.V.row(8) - (near_in.V.row(9) - near_in.V.row(8))).norm(), 1e-15);
  const auto bad = edit(quote(s2) + " --out " + quote(dir_ / "bad") + " --weld 0.5");
  EXPECT_EQ(bad.exit_code, 1) << bad.out;
  EXPECT_NE(bad.out.find("weld = 0.5: expected a tolerance"), std::string::npos) << bad.out;
}

// ---- row 1: normals of the written mesh ------------------------------------------------------

// A sphere as OBJ with smooth per-vertex normals (vn index = v index) or flat per-face normals,
// and a handle that pulls a pole outward: the written normals must be those of the deformed faces.
void check_normals(const fs::path& dir, bool flat) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  test::sphere_mesh(2, V, F);
  std::string obj;
  for (Eigen::Index i = 0; i < V.rows(); ++i) obj += fmt::format("v {} {} {}\n", V(i, 0), V(i, 1), V(i, 2));
  Eigen::MatrixXd N = flat ? Eigen::MatrixXd(F.rows(), 3) : V;  // the unit sphere's normals are its positions
  for (Eigen::Index f = 0; flat && f < F.rows(); ++f) {
    const Eigen::Vector3d a = V.row(F(f, 0)), b = V.row(F(f, 1)), c = V.row(F(f, 2));
    N.row(f) = (b - a).cross(c - a).normalized().transpose();
  }
  for (Eigen::Index i = 0; i < N.rows(); ++i) obj += fmt::format("vn {} {} {}\n", N(i, 0), N(i, 1), N(i, 2));
  for (Eigen::Index f = 0; f < F.rows(); ++f) {
    obj += "f";
    for (int k = 0; k < 3; ++k) obj += fmt::format(" {}//{}", F(f, k) + 1, (flat ? f : F(f, k)) + 1);
    obj += "\n";
  }
  write(dir / "sphere.obj", obj);
  int top = 0, bottom = 0;
  for (Eigen::Index i = 0; i < V.rows(); ++i) {
    if (V(i, 1) > V(top, 1)) top = static_cast<int>(i);
    if (V(i, 1) < V(bottom, 1)) bottom = static_cast<int>(i);
  }
  // The bottom pinned, so the sphere bends instead of moving as a whole.
  write(dir / "spec.json", fmt::format(R"({{"mesh": "sphere.obj", "handles": [{{"vertex": {}, "offset": [0.4, 0.6, 0]}},
    {{"vertex": {}, "offset": [0, 0, 0]}}], "prior": "none", "iterations": 200}})", top, bottom));
  const auto r = edit(quote(dir / "spec.json") + " --out " + quote(dir / "out") + " -q");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  const Mesh out = read_mesh(dir / "out" / "sphere.obj");
  ASSERT_EQ(out.N.rows(), N.rows());  // the file's normal indices, one for one
  ASSERT_EQ(out.FN.rows(), F.rows());
  double max_change = 0, worst = 0;
  for (Eigen::Index f = 0; f < F.rows(); ++f) {
    const Eigen::Vector3d a = out.V.row(out.F(f, 0)), b = out.V.row(out.F(f, 1)), c = out.V.row(out.F(f, 2));
    const Eigen::Vector3d face_n = (b - a).cross(c - a).normalized();
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3d n = out.N.row(out.FN(f, k));
      EXPECT_NEAR(n.norm(), 1.0, 1e-12);
      max_change = std::max(max_change, (n - N.row(out.FN(f, k)).transpose()).norm());
      worst = std::max(worst, std::acos(std::clamp(n.dot(face_n), -1.0, 1.0)));
    }
  }
  EXPECT_GT(max_change, 0.05);  // the edit bent the sphere: old normals are wrong
  if (flat) {
    EXPECT_LT(worst, 1e-7);  // each face's own normal (acos near 1: 1e-7 rad is a dot product 1 − 5e-15)
  } else {
    // A vertex normal is the area-weighted mean of its faces' normals: within a right angle of
    // every incident face on a smooth surface, and exactly that mean.
    EXPECT_LT(worst * 180 / M_PI, 60.0);
    for (Eigen::Index v = 0; v < out.V.rows(); ++v) {
      Eigen::Vector3d sum = Eigen::Vector3d::Zero();
      for (Eigen::Index f = 0; f < F.rows(); ++f)
        for (int k = 0; k < 3; ++k)
          if (out.F(f, k) == v) {
            const Eigen::Vector3d a = out.V.row(out.F(f, 0)), b = out.V.row(out.F(f, 1)), c = out.V.row(out.F(f, 2));
            sum += (b - a).cross(c - a);
          }
      EXPECT_LT((out.N.row(v).transpose() - sum.normalized()).norm(), 1e-12) << v;
    }
  }
}

TEST_F(EditInput, WrittenVertexNormalsAreTheDeformedFacesAreaWeighted) { check_normals(dir_, false); }
TEST_F(EditInput, WrittenFaceNormalsAreTheDeformedFacesOwn) { check_normals(dir_, true); }

// ---- rows 11 and 16: what the spec deserves to hear -----------------------------------------

TEST_F(EditInput, WarningsNameTheHandlesAndFacesConcerned) {
  // Two separate parts: the grid (faces 0-7) and a closed tetrahedron (faces 8-11) beside it.
  write(dir_ / "two.off", grid_off("0", "3 0 0\n4 0 0\n3 1 0\n3 0 1\n", "3 9 11 10\n3 9 10 12\n3 10 11 12\n3 11 9 12\n", 4, 4));
  // A handle on the tetrahedron with region "all": that part moves as a whole.
  const auto r = edit(quote(spec("two.off", "", R"([{"vertex": 12, "offset": [0, 0, 0.5]}])")) + " --out " +
                      quote(dir_ / "a") + " -q");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(r.out.find("region: handle 0 is on a separate part of the mesh (component 1 of 2: 4 faces from face 8)"),
            std::string::npos)
      << r.out;
  EXPECT_NE(r.out.find("pin it (a handle with offset [0, 0, 0] on it)"), std::string::npos) << r.out;
  // Pinned: no such warning.
  const auto p = edit(quote(spec("two.off", "", R"([{"vertex": 12, "offset": [0, 0, 0.5]}, {"vertex": 9, "offset": [0, 0, 0]}])")) +
                      " --out " + quote(dir_ / "p") + " -q");
  ASSERT_EQ(p.exit_code, 0) << p.out;
  EXPECT_EQ(p.out.find("separate part"), std::string::npos) << p.out;
  // A part that touches the rest at a vertex is held there: no such warning.
  write(dir_ / "touch.off", grid_off("0", "1.5 1 0\n1.5 1.5 0\n", "3 8 9 10\n", 2, 1));
  const auto t = edit(quote(spec("touch.off", "", R"([{"vertex": 10, "offset": [0, 0, 0.5]}])")) + " --out " +
                      quote(dir_ / "t") + " -q");
  ASSERT_EQ(t.exit_code, 0) << t.out;
  EXPECT_EQ(t.out.find("separate part"), std::string::npos) << t.out;
  // The grid's part with a region that ends on it: no such warning either.
  const auto g = edit(quote(spec("two.off", R"(, "region": {"faces": [0, 1, 2, 3]})")) + " --out " + quote(dir_ / "g") + " -q");
  ASSERT_EQ(g.exit_code, 0) << g.out;
  EXPECT_EQ(g.out.find("separate part"), std::string::npos) << g.out;

  // The same point with two targets, and a rigidity mask wholly outside the region.
  write(dir_ / "grid.off", grid_off());
  const auto d = edit(quote(spec("grid.off", R"(, "region": {"faces": [0, 1, 2, 3]}, "rigid": {"faces": [6, 7]})",
                                 R"([{"vertex": 4, "offset": [0, 0, 0.1]}, {"vertex": 4, "offset": [0, 0, -0.1]}])")) +
                      " --out " + quote(dir_ / "d") + " -q");
  ASSERT_EQ(d.exit_code, 0) << d.out;
  EXPECT_NE(d.out.find("handles 0 and 1 are the same surface point with different targets"), std::string::npos) << d.out;
  EXPECT_NE(d.out.find("rigid: none of the mask's 2 face(s) (first: 6) is in the region"), std::string::npos) << d.out;
}

// ---- row 10: `metrics --spec` on another mesh, and its region count --------------------------

TEST_F(EditInput, MetricsRefusesASpecForAnotherMeshAndCountsTheRegionAsEditDoes) {
  write(dir_ / "two.off", grid_off("0", "3 0 0\n4 0 0\n3 1 0\n3 0 1\n", "3 9 11 10\n3 9 10 12\n3 10 11 12\n3 11 9 12\n", 4, 4));
  const fs::path s = spec("two.off");  // region "all", a handle on the grid: the edit moves the grid's 8 faces
  const auto e = edit(quote(s) + " --out " + quote(dir_ / "out"));
  ASSERT_EQ(e.exit_code, 0) << e.out;
  std::smatch m;
  ASSERT_TRUE(std::regex_search(e.out, m, std::regex("region (\\d+) faces"))) << e.out;
  EXPECT_EQ(m[1], "8");
  const auto mj = run_redirected("metrics " + quote(dir_ / "two.off") + " " + quote(dir_ / "out" / "two.off") +
                                     " --spec " + quote(s) + " --json",
                                 "2>/dev/null");
  ASSERT_EQ(mj.exit_code, 0) << mj.out;
  EXPECT_EQ(json::parse(mj.out)["region_faces"], 8) << mj.out;

  write(dir_ / "grid.off", grid_off());
  const auto bad = run("metrics " + quote(dir_ / "grid.off") + " " + quote(dir_ / "grid.off") + " --spec " + quote(s));
  EXPECT_EQ(bad.exit_code, 1) << bad.out;
  EXPECT_EQ(lines(bad.out), 1) << bad.out;
  EXPECT_NE(bad.out.find("has 13 vertices and 12 faces, but INPUT"), std::string::npos) << bad.out;
  EXPECT_NE(bad.out.find("the spec is for another mesh"), std::string::npos) << bad.out;
  // A copy of the spec's mesh is the same mesh.
  fs::copy_file(dir_ / "two.off", dir_ / "copy.off");
  const auto copy = run("metrics " + quote(dir_ / "copy.off") + " " + quote(dir_ / "out" / "two.off") + " --spec " + quote(s));
  EXPECT_EQ(copy.exit_code, 0) << copy.out;
}

// ---- row 9: the single-file advice's option exists on `edit` ---------------------------------

TEST_F(EditInput, EditTakesTheModelOptionsTheSingleFileAdviceNames) {
  write(dir_ / "grid.off", grid_off());
  fs::create_directories(dir_ / "configs" / "unet");
  const auto r = edit(quote(spec("grid.off")) + " --out " + quote(dir_ / "out") + " -q --model-config " +
                      quote(dir_ / "configs") + " --tokenizer " + quote(dir_ / "configs") + " --prediction v");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  const json resolved = json::parse(read_text(dir_ / "out" / "spec.resolved.json"));
  EXPECT_EQ(resolved["model_config"], (dir_ / "configs").string());
  EXPECT_EQ(resolved["prediction"], "v");
  // Handed to the loader: a diffusers folder with --model-config is the loader's own refusal.
  fs::create_directories(dir_ / "sd" / "unet");
  write(dir_ / "sd" / "model_index.json", "{}");
  const auto l = edit(quote(spec("grid.off", R"(, "prior": "dds")")) + " --out " + quote(dir_ / "l") + " --model " +
                      quote(dir_ / "sd") + " --model-config " + quote(dir_ / "configs"));
  EXPECT_EQ(l.exit_code, 1) << l.out;
  EXPECT_NE(l.out.find("--model-config"), std::string::npos) << l.out;
  EXPECT_NE(l.out.find("only for a single-file checkpoint"), std::string::npos) << l.out;
}

// ---- row 16: the CLI's polish ----------------------------------------------------------------

TEST(CliPolish, AnUnknownCommandIsNamedWithTheCommands) {
  const auto r = run("nosuch");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_EQ(lines(r.out), 1) << r.out;
  EXPECT_NE(r.out.find("dragd3d: error: unknown command 'nosuch'; commands: edit, arap, metrics"), std::string::npos)
      << r.out;
  EXPECT_EQ(run("-q nosuch").exit_code, r.exit_code);
  EXPECT_EQ(run("--version").exit_code, 0);
}

TEST(CliPolish, HelpShowsNoFlagDefaultsInBraces) {
  for (const char* cmd : {"edit", "arap", "metrics", "batch", "render", "txt2img", "model-check", "serve", "model-info",
                          "info"}) {
    const auto r = run(std::string(cmd) + " --help");
    EXPECT_EQ(r.exit_code, 0) << cmd;
    EXPECT_FALSE(std::regex_search(r.out, std::regex("--[a-z-]+\\{(true|false)\\}"))) << cmd << ":\n" << r.out;
  }
  EXPECT_NE(run("edit --help").out.find("--no-renders"), std::string::npos);
}

TEST(CliPolish, InfoJsonOnAnUnreadableFilePrintsAJsonError) {
  const auto dir = test::temp_dir("info-json-error");
  write(dir / "broken.off", "OFF\n4 4 0\n0 0 0\n");
  for (const fs::path& p : {dir / "broken.off", dir / "missing.obj"}) {
    const auto out = run_redirected("info --json " + quote(p), "2>/dev/null");
    EXPECT_EQ(out.exit_code, 1) << out.out;
    const json j = json::parse(out.out);  // stdout is one JSON object
    EXPECT_EQ(j["file"], p.string());
    EXPECT_EQ(j["readable"], false);
    EXPECT_NE(j["error"].get<std::string>().find(p.filename().string()), std::string::npos) << j.dump();
    const auto both = run_redirected("info --json " + quote(p), "2>&1 >/dev/null");
    EXPECT_EQ(both.out.rfind("dragd3d: error: ", 0), 0u) << both.out;  // and the usual line on stderr
  }
}

}  // namespace
}  // namespace dragd3d
