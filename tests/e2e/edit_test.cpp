// `dragd3d edit` end to end: the chair case geometry-only (what a user sees: files, handle error,
// untouched vertices outside the region, no flips), reproducibility, Ctrl-C, the examples, and
// every bad-spec case (one-line error naming the field, non-zero exit, no output files).
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "dragd3d/mesh/mesh_io.h"
#include "edit_cli_util.h"
#include "support/fixtures.h"

namespace dragd3d {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using test::edit;
using test::quote;
using test::read_log;
using test::read_text;

fs::path chair_dir() { return test::shared_dir().empty() ? fs::path() : test::shared_dir() / "cases" / "chair"; }

int count_files(const fs::path& dir) {
  if (!fs::exists(dir)) return 0;
  int n = 0;
  for (const auto& e : fs::recursive_directory_iterator(dir))
    if (e.is_regular_file()) ++n;
  return n;
}

TEST(EditCli, ChairGeometryOnly2000Iterations) {
  DRAGD3D_REQUIRE_DATA(chair_dir() / "edit.json", "chair case");
  const fs::path out = test::temp_dir("edit-chair") / "out";
  const auto r = edit(quote(chair_dir() / "edit.json") + " --prior none --out " + quote(out));
  ASSERT_EQ(r.exit_code, 0) << r.out;
  for (const char* f : {"mesh.obj", "mesh.mtl", "log.jsonl", "spec.resolved.json", "before.png", "after.png"})
    EXPECT_TRUE(fs::exists(out / f)) << f << "\n" << r.out;
  const auto log = read_log(out / "log.jsonl");
  ASSERT_EQ(log.size(), 2001u);
  for (const char* k : {"iteration", "loss", "user", "reg", "boundary", "prior", "max_handle_error",
                        "max_handle_error_pct", "lr", "ms"})
    EXPECT_TRUE(log[0].contains(k)) << k;
  const json& final = log.back();
  EXPECT_TRUE(final["final"].get<bool>());
  EXPECT_FALSE(final["partial"].get<bool>());
  EXPECT_EQ(final["iterations_done"], 2000);
  std::printf("[chair cli] max handle error %.5g (%.3f%% of diagonal), flipped faces %d of %d\n",
              final["max_handle_error"].get<double>(), final["max_handle_error_pct"].get<double>(),
              final["flipped_faces"].get<int>(), final["roi_faces"].get<int>());
  EXPECT_LE(final["max_handle_error_pct"].get<double>(), 2.0);
  EXPECT_EQ(final["flipped_faces"], 0);

  const Mesh in = read_mesh(chair_dir() / "mesh.obj");
  const Mesh res = read_mesh(out / "mesh.obj");
  ASSERT_EQ(res.num_vertices(), in.num_vertices());
  ASSERT_EQ(res.F, in.F);
  EXPECT_EQ(res.UV, in.UV);
  EXPECT_EQ(res.FUV, in.FUV);
  ASSERT_EQ(res.materials.size(), in.materials.size());
  const json spec = json::parse(read_text(chair_dir() / "edit.json"));
  std::vector<char> in_roi(in.num_vertices(), 0);
  for (int f : spec["region"]["faces"]) for (int c = 0; c < 3; ++c) in_roi[in.F(f, c)] = 1;
  int changed_outside = 0, changed_inside = 0;
  for (int v = 0; v < in.num_vertices(); ++v) {
    bool same = true;
    for (int k = 0; k < 3; ++k) same &= std::memcmp(&res.V(v, k), &in.V(v, k), sizeof(double)) == 0;
    (in_roi[v] ? changed_inside : changed_outside) += same ? 0 : 1;
  }
  EXPECT_EQ(changed_outside, 0);
  EXPECT_GT(changed_inside, 100);
  const json resolved = json::parse(read_text(out / "spec.resolved.json"));
  EXPECT_EQ(resolved["prior"], "none");
  EXPECT_EQ(resolved["iterations"], 2000);
  EXPECT_EQ(resolved["weights"]["a"], 0.6);
}

TEST(EditCli, ScreenSpecRecordsResolvedHandles) {
  DRAGD3D_REQUIRE_DATA(chair_dir() / "edit_screen.json", "chair case");
  const fs::path out = test::temp_dir("edit-screen") / "out";
  const auto r = edit(quote(chair_dir() / "edit_screen.json") + " --prior none --iterations 5 --quiet --out " + quote(out));
  ASSERT_EQ(r.exit_code, 0) << r.out;
  EXPECT_EQ(r.out, "");  // --quiet
  const json resolved = json::parse(read_text(out / "spec.resolved.json"));
  EXPECT_EQ(resolved["handles"][0]["face"], 4897);
  EXPECT_EQ(resolved["handles"][1]["face"], 3921);
  EXPECT_TRUE(resolved["handles"][0].contains("target"));
  EXPECT_TRUE(resolved["handles"][0]["resolved_from"].contains("target_screen"));
  // The resolved spec runs as it is and gives the same result.
  const fs::path out2 = out.parent_path() / "again";
  const auto r2 = edit(quote(out / "spec.resolved.json") + " --quiet --out " + quote(out2));
  ASSERT_EQ(r2.exit_code, 0) << r2.out;
  EXPECT_EQ(read_text(out2 / "mesh.obj"), read_text(out / "mesh.obj"));
}

TEST(EditCli, SameSpecAndSeedGiveByteIdenticalOutputs) {
  DRAGD3D_REQUIRE_DATA(chair_dir() / "edit.json", "chair case");
  const fs::path dir = test::temp_dir("edit-repeat");
  const std::string args = quote(chair_dir() / "edit.json") + " --prior none --iterations 300 --seed 3 --quiet --out " +
                           quote(dir / "out");
  ASSERT_EQ(edit(args).exit_code, 0);
  const std::string mesh1 = read_text(dir / "out" / "mesh.obj"), spec1 = read_text(dir / "out" / "spec.resolved.json");
  auto strip_ms = [](std::vector<json> log) {  // wall times differ between runs
    for (auto& l : log) l.erase("ms"), l.erase("stages");
    return log;
  };
  const auto log1 = strip_ms(read_log(dir / "out" / "log.jsonl"));
  ASSERT_EQ(edit(args).exit_code, 0);
  EXPECT_EQ(read_text(dir / "out" / "mesh.obj"), mesh1);
  EXPECT_EQ(read_text(dir / "out" / "spec.resolved.json"), spec1);
  EXPECT_EQ(strip_ms(read_log(dir / "out" / "log.jsonl")), log1);
}

TEST(EditCli, InterruptWritesPartialResult) {
  DRAGD3D_REQUIRE_DATA(chair_dir() / "edit.json", "chair case");
  const fs::path out = test::temp_dir("edit-sigint") / "out";
  const std::string cmd = quote(test::dragd3d_binary()) + " edit " + quote(chair_dir() / "edit.json") +
                          " --prior none --iterations 100000000 --quiet --out " + quote(out);
  // Background jobs of a non-interactive shell start with SIGINT ignored until dragd3d installs
  // its handler, so the signal is sent once iterations are running (the log's temporary exists).
  const std::string wait_running = "for i in $(seq 600); do ls " + quote(out) +
                                   "/log.jsonl.tmp-* >/dev/null 2>&1 && break; sleep 0.1; done; sleep 0.5";
  const auto r = test::run_command("(timeout 300 " + cmd + " & pid=$!; " + wait_running +
                                   "; kill -INT $pid; wait $pid; echo exit=$?)");
  EXPECT_NE(r.out.find("exit=130"), std::string::npos) << r.out;
  const auto log = read_log(out / "log.jsonl");
  ASSERT_GE(log.size(), 2u);
  EXPECT_TRUE(log.back()["partial"].get<bool>());
  EXPECT_EQ(log.back()["iterations_done"].get<int>(), static_cast<int>(log.size()) - 1);
  EXPECT_TRUE(fs::exists(out / "mesh.obj"));
}

TEST(EditCli, ExamplesRun) {
  DRAGD3D_REQUIRE_DATA(test::cgal_mesh_dir(), "CGAL meshes");
  const fs::path dir = test::temp_dir("edit-examples");
  for (const char* name : {"elephant_trunk", "armadillo_arm", "femur_stretch"}) {
    const fs::path spec = test::source_dir() / "examples" / (std::string(name) + ".json");
    const auto r = edit(quote(spec) + " --iterations 20 --quiet --out " + quote(dir / name));
    EXPECT_EQ(r.exit_code, 0) << name << ": " << r.out;
    EXPECT_TRUE(fs::exists(dir / name / "log.jsonl")) << name;
  }
}

// The paper's ablation switches (§4) and --optimiser as flags: recorded in spec.resolved.json,
// and the vertex parameterisation and the regulariser switch change the result.
TEST(EditCli, AblationFlagsReachTheEdit) {
  DRAGD3D_REQUIRE_DATA(test::cgal_mesh_dir(), "CGAL meshes");
  const fs::path dir = test::temp_dir("edit-ablations");
  const fs::path spec = test::source_dir() / "examples" / "elephant_trunk.json";
  const auto base = edit(quote(spec) + " --iterations 50 --quiet --no-renders --out " + quote(dir / "base"));
  ASSERT_EQ(base.exit_code, 0) << base.out;
  const auto r = edit(quote(spec) + " --iterations 50 --quiet --no-renders --parameterisation vertex --view-sampling fixed " +
                      "--no-texture --no-regulariser --optimiser adan --out " + quote(dir / "ablated"));
  ASSERT_EQ(r.exit_code, 0) << r.out;
  const nlohmann::json j = nlohmann::json::parse(read_text(dir / "ablated" / "spec.resolved.json"));
  EXPECT_EQ(j["parameterisation"], "vertex");
  EXPECT_EQ(j["view_sampling"], "fixed");
  EXPECT_EQ(j["texture"], false);
  EXPECT_EQ(j["regulariser"], false);
  EXPECT_EQ(j["optimiser"], "adan");
  const nlohmann::json d = nlohmann::json::parse(read_text(dir / "base" / "spec.resolved.json"));
  EXPECT_EQ(d["parameterisation"], "rotation_stretch");
  EXPECT_EQ(d["view_sampling"], "random");
  EXPECT_EQ(d["texture"], true);
  EXPECT_EQ(d["regulariser"], true);
  EXPECT_EQ(d["optimiser"], "adan_prox");
  EXPECT_NE(read_text(dir / "ablated" / "elephant.off"), read_text(dir / "base" / "elephant.off"));
  const std::vector<nlohmann::json> log = read_log(dir / "ablated" / "log.jsonl");
  EXPECT_EQ(log.front()["reg"], 0.0);
  const auto bad = edit(quote(spec) + " --view-sampling sideways --out " + quote(dir / "bad"));
  EXPECT_EQ(bad.exit_code, 1);
  EXPECT_NE(bad.out.find("--view-sampling = \"sideways\": expected random or fixed"), std::string::npos) << bad.out;
  const auto bad2 = edit(quote(spec) + " --parameterisation verts --out " + quote(dir / "bad"));
  EXPECT_EQ(bad2.exit_code, 1);
  EXPECT_NE(bad2.out.find("\"vertex\""), std::string::npos) << bad2.out;
  EXPECT_FALSE(fs::exists(dir / "bad"));
}

TEST(EditCli, HelpListsOptionsWithDefaults) {
  const auto r = edit("--help");
  EXPECT_EQ(r.exit_code, 0);
  for (const char* o : {"--prior", "--iterations", "--out", "--seed", "--boundary", "--mode", "--quiet", "default"})
    EXPECT_NE(r.out.find(o), std::string::npos) << o;
}

// ---- bad specifications ----------------------------------------------------------------------

class BadSpec : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = test::temp_dir(std::string("edit-bad-") + ::testing::UnitTest::GetInstance()->current_test_info()->name());
    std::ofstream off(dir_ / "tri.off");
    // A 2×2 grid of squares, 8 triangles.
    off << "OFF\n9 8 0\n";
    for (int y = 0; y < 3; ++y)
      for (int x = 0; x < 3; ++x) off << x * 0.5 << " " << y * 0.5 << " 0\n";
    for (int y = 0; y < 2; ++y)
      for (int x = 0; x < 2; ++x) {
        const int a = 3 * y + x;
        off << "3 " << a << " " << a + 1 << " " << a + 4 << "\n3 " << a << " " << a + 4 << " " << a + 3 << "\n";
      }
  }
  // Runs `edit` on `spec` and checks the contract: exit 1, one line naming `field`, no output.
  void expect_error(const std::string& spec, const std::string& field, const std::string& extra = "") {
    std::ofstream(dir_ / "spec.json") << spec;
    const fs::path out = dir_ / "out";
    const auto r = edit(quote(dir_ / "spec.json") + " --prior none --out " + quote(out) + " " + extra);
    EXPECT_EQ(r.exit_code, 1) << r.out;
    EXPECT_EQ(r.out.rfind("dragd3d: error: ", 0), 0u) << r.out;
    EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n'), 1) << r.out;
    EXPECT_NE(r.out.find(field), std::string::npos) << "expected '" << field << "' in: " << r.out;
    EXPECT_EQ(count_files(out), 0) << r.out;
    EXPECT_FALSE(fs::exists(out)) << r.out;
  }
  static std::string spec_with(const std::string& handles, const std::string& rest = "") {
    return R"({"mesh": "tri.off", "handles": )" + handles + rest + "}";
  }
  fs::path dir_;
};

const std::string kGoodHandle = R"([{"vertex": 4, "offset": [0, 0, 0.1]}])";

TEST_F(BadSpec, UnknownKey) { expect_error(spec_with(kGoodHandle, R"(, "iteratons": 10)"), "iteratons: unknown key"); }
TEST_F(BadSpec, UnknownNestedKey) {
  expect_error(spec_with(R"([{"vertex": 4, "offset": [0, 0, 0.1], "weight": 2}])"), "handles[0].weight: unknown key");
}
TEST_F(BadSpec, HandleIndexOutOfRange) {
  expect_error(spec_with(R"([{"vertex": 9, "offset": [0, 0, 0.1]}])"), "handles[0].vertex = 9 is out of range");
}
TEST_F(BadSpec, HandleFaceOutOfRange) {
  expect_error(spec_with(R"([{"face": 8, "barycentric": [1, 0, 0], "offset": [0, 0, 0.1]}])"),
               "handles[0].face = 8 is out of range");
}
TEST_F(BadSpec, BarycentricNotSummingToOne) {
  expect_error(spec_with(R"([{"face": 2, "barycentric": [0.5, 0.3, 0.3], "offset": [0, 0, 0.1]}])"),
               "handles[0].barycentric");
}
TEST_F(BadSpec, EmptyRegion) { expect_error(spec_with(kGoodHandle, R"(, "region": {"faces": []})"), "region"); }
TEST_F(BadSpec, RegionWithoutTheHandle) {
  expect_error(spec_with(R"([{"vertex": 8, "offset": [0, 0, 0.1]}])", R"(, "region": {"faces": [0, 1]})"),
               "handles[0].vertex = 8 is not on any face of the region");
}
TEST_F(BadSpec, NaNTarget) {
  expect_error(spec_with(R"([{"vertex": 4, "target": [0.5, NaN, 0]}])"), "handles[0].target[1] = NaN");
}
TEST_F(BadSpec, MissingMeshFile) {
  expect_error(R"({"mesh": "missing.obj", "handles": )" + kGoodHandle + "}", "mesh = \"missing.obj\": file not found");
}
TEST_F(BadSpec, UnwritableOutputFolder) {
  std::ofstream(dir_ / "file") << "x";
  std::ofstream(dir_ / "spec.json") << spec_with(kGoodHandle);
  const auto r = edit(quote(dir_ / "spec.json") + " --prior none --out " + quote(dir_ / "file" / "out"));
  EXPECT_EQ(r.exit_code, 1) << r.out;
  EXPECT_NE(r.out.find("dragd3d: error: output = "), std::string::npos) << r.out;
  EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n'), 1) << r.out;
  if (::geteuid() != 0) {  // permissions do not stop root
    fs::create_directories(dir_ / "ro");
    ::chmod((dir_ / "ro").c_str(), 0555);
    const auto r2 = edit(quote(dir_ / "spec.json") + " --prior none --out " + quote(dir_ / "ro" / "out"));
    ::chmod((dir_ / "ro").c_str(), 0755);
    EXPECT_EQ(r2.exit_code, 1) << r2.out;
    EXPECT_NE(r2.out.find("dragd3d: error: output = "), std::string::npos) << r2.out;
    EXPECT_FALSE(fs::exists(dir_ / "ro" / "out"));
  }
}
TEST_F(BadSpec, IterationsNotPositive) {
  expect_error(spec_with(kGoodHandle, R"(, "iterations": 0)"), "iterations = 0 must be positive");
  expect_error(spec_with(kGoodHandle), "iterations = -3 must be positive", "--iterations -3");
}
TEST_F(BadSpec, PriorFields) {
  expect_error(spec_with(kGoodHandle, R"(, "views": 0)"), "views = 0: expected an integer in [1, 64]");
  expect_error(spec_with(kGoodHandle, R"(, "resolution": 0)"), "resolution = 0: expected an integer in [1, 4096]");
  expect_error(spec_with(kGoodHandle, R"(, "t_range": [0.9, 0.1])"), "t_range = [0.9, 0.1]");
  expect_error(spec_with(kGoodHandle, R"(, "t_range": 0.5)"), "t_range must be [t_min, t_max]");
  expect_error(spec_with(kGoodHandle, R"(, "dtype": "float8")"), "dtype = \"float8\"");
  expect_error(spec_with(kGoodHandle, R"(, "weights": {"prior": -1})"), "weights.prior");
  expect_error(spec_with(kGoodHandle), "t_range = [0.5, 0.2]", "--t-range 0.5 0.2");
}
TEST_F(BadSpec, PriorWithAModelThatIsNotOnDisk) {
  // The default prior (dds) with a model id that no local cache holds: the error says how to point
  // at weights on disk, before anything is written.
  std::ofstream(dir_ / "spec.json") << spec_with(kGoodHandle, R"(, "model": "nobody/no-such-model")");
  const auto r = edit(quote(dir_ / "spec.json") + " --out " + quote(dir_ / "out"));
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n'), 1) << r.out;
  EXPECT_NE(r.out.find("spec.json: model 'nobody/no-such-model'"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("--model /path/to/diffusers-folder"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(dir_ / "out"));
}

}  // namespace
}  // namespace dragd3d
