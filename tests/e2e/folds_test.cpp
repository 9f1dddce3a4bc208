// The fold set (bench/folds/, issue 35) from the command line: on large drags of real meshes the
// default edit creates no more flipped faces and no more self-intersections than `dragd3d arap`
// on the same spec and reaches its handles within 1 % of the diagonal, where the released code's
// model (`--no-fold-guard`) folds. Numbers from `dragd3d metrics --json`, as a user gets them.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "edit_cli_util.h"
#include "support/fixtures.h"

namespace dragd3d {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

struct Quality {
  int flips = 0, self_intersections = 0;
  double handle_pct = 0;
};

Quality measure(const fs::path& spec, const fs::path& input, const fs::path& result) {
  const auto r = test::run_command(test::quote(test::dragd3d_binary()) + " metrics " + test::quote(input) + " " +
                                   test::quote(result) + " --spec " + test::quote(spec) + " --json");
  EXPECT_EQ(r.exit_code, 0) << r.out;
  const json m = json::parse(r.out.substr(r.out.find('{')));
  return {m["flipped_faces"]["count"].get<int>(), m["self_intersections"]["created"].get<int>(),
          m["handle_error"]["max_pct"].get<double>()};
}

class FoldSet : public ::testing::TestWithParam<const char*> {};

TEST_P(FoldSet, TheDefaultEditFoldsNoMoreThanArap) {
  DRAGD3D_REQUIRE_DATA(test::cgal_mesh_dir(), "the CGAL demo meshes");
  const std::string name = GetParam();
  const fs::path spec = test::source_dir() / "bench/folds" / (name + ".json");
  std::ifstream in(spec);
  const json js = json::parse(in);
  const fs::path mesh = (spec.parent_path() / js["mesh"].get<std::string>()).lexically_normal();
  const fs::path out = test::temp_dir("folds-" + name);
  const std::string common = test::quote(spec) + " --no-renders --no-report -q --out ";
  auto run = [&](const std::string& args) {
    const auto r = test::edit(args);
    EXPECT_EQ(r.exit_code, 0) << r.out;
  };
  run(common + test::quote(out / "guard"));
  run(common + test::quote(out / "released") + " --no-fold-guard");
  const auto a = test::run_command(test::quote(test::dragd3d_binary()) + " arap " + test::quote(spec) + " -q --out " +
                                   test::quote(out / "arap"));
  ASSERT_EQ(a.exit_code, 0) << a.out;
  const fs::path file = mesh.filename();
  const Quality guard = measure(spec, mesh, out / "guard" / file);
  const Quality released = measure(spec, mesh, out / "released" / file);
  const Quality arap = measure(spec, mesh, out / "arap" / file);
  std::cout << name << " flips / self-intersections / handle %: default " << guard.flips << " / "
            << guard.self_intersections << " / " << guard.handle_pct << ", released model " << released.flips
            << " / " << released.self_intersections << " / " << released.handle_pct << ", ARAP " << arap.flips
            << " / " << arap.self_intersections << " / " << arap.handle_pct << "\n";
  EXPECT_LE(guard.flips, arap.flips);
  EXPECT_LE(guard.self_intersections, arap.self_intersections);
  EXPECT_LE(guard.handle_pct, 1.0);
  // The case is one where the released model folds (what the guard is for).
  EXPECT_GT(released.flips + released.self_intersections, arap.flips + arap.self_intersections);
}

INSTANTIATE_TEST_SUITE_P(Cases, FoldSet,
                         ::testing::Values("cow_nose", "cow_belly_screen", "cow_nose_pinned", "elephant_foot",
                                           "elephant_trunk_rigid"));

}  // namespace
}  // namespace dragd3d
