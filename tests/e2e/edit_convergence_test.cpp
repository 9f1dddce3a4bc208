// The soft boundary's convergence (issue 19, DESIGN §1.3, docs/edit.md "optimiser") end to end on
// the elephant example, the case that cycles with the released code's dynamics: with
// `"optimiser": "adan"` the losses are the released dynamics' (values logged by dragd3d before the
// option existed, to 1e-9 relative) and L_bd is in its period-2 limit cycle; the default
// (`adan_prox`) converges there, and its handle error and flipped faces are no worse.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <vector>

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

constexpr int kIterations = 400;

// The elephant example with an absolute mesh path, `extra` merged in, run for kIterations.
std::vector<json> run_elephant(const std::string& name, const json& extra, int iterations = kIterations) {
  const fs::path ex = test::source_dir() / "examples";
  json spec = json::parse(read_text(ex / "elephant_trunk.json"));
  spec["mesh"] = (ex / spec["mesh"].get<std::string>()).lexically_normal().string();
  spec.erase("output");
  spec.update(extra);
  const fs::path dir = test::temp_dir("edit-convergence-" + name);
  std::ofstream(dir / "spec.json") << spec.dump();
  const auto r = edit(quote(dir / "spec.json") + " --iterations " + std::to_string(iterations) +
                      " --no-renders --no-report --quiet --out " + quote(dir / "out"));
  EXPECT_EQ(r.exit_code, 0) << r.out;
  return read_log(dir / "out" / "log.jsonl");
}

// The measure: median over the last 200 iterations of |L_k − L_{k−1}| / L_{k−1}.
double median_relative_change(const std::vector<json>& log) {
  std::vector<double> rel;
  const int n = static_cast<int>(log.size()) - 1;  // the last line is the final evaluation
  for (int k = n - 200; k < n; ++k) {
    const double a = log[k - 1]["loss"].get<double>(), b = log[k]["loss"].get<double>();
    rel.push_back(std::abs(b - a) / std::abs(a));
  }
  std::nth_element(rel.begin(), rel.begin() + 100, rel.end());
  return rel[100];
}

bool have_elephant() { return fs::exists(test::source_dir() / "data" / "cgal" / "meshes" / "elephant.off"); }

TEST(EditConvergence, AdanOptimiserGivesTheReleasedDynamics) {
  if (!have_elephant()) GTEST_SKIP() << "skipped: data/cgal/meshes/elephant.off missing (scripts/setup.sh --deps-only)";
  const std::vector<json> log = run_elephant("adan", {{"optimiser", "adan"}, {"fold_guard", false}});
  ASSERT_EQ(log.size(), kIterations + 1u);
  // Logged by dragd3d before the option (commit b6cf274, examples/elephant_trunk.json --iterations 400).
  const std::vector<std::pair<int, double>> golden = {
      {0, 1.9199999999999853},    {1, 3.7384906930577184},   {2, 2.779922159320064},
      {50, 0.28791254961856333},  {150, 0.06118394283665331}, {299, 0.08137509278185404},
      {300, 0.03480280038674095}, {301, 0.08118404886736462}, {398, 0.02935587602582307},
      {399, 0.07390062639445567}, {400, 0.02927698712542507},  // 400: the final evaluation
  };
  for (const auto& [k, loss] : golden)
    EXPECT_NEAR(log[k]["loss"].get<double>(), loss, 1e-9 * loss) << "iteration " << k;
  const double m = median_relative_change(log);
  std::printf("adan: median relative change of L_total over iterations %d-%d: %.3g %%\n", kIterations - 200,
              kIterations - 1, 100 * m);
  EXPECT_GT(m, 0.5);  // the limit cycle: L_bd alternates between two values
}

// The paper's settings (`--optimiser adan --no-fold-guard`) on the paper's chair: the losses
// dragd3d logged before the fold guard existed (84584b2, `dragd3d edit chair/edit.json --prior
// none --optimiser adan`), to 1e-9 relative, and the same final handle error.
TEST(EditConvergence, ThePapersSettingsReproduceTheChairAsBeforeTheFoldGuard) {
  const fs::path spec = test::shared_dir().empty() ? fs::path() : test::shared_dir() / "cases/chair/edit.json";
  DRAGD3D_REQUIRE_DATA(spec, "the chair case");
  const fs::path dir = test::temp_dir("edit-convergence-chair");
  const auto r = edit(quote(spec) + " --prior none --optimiser adan --no-fold-guard --no-renders --no-report --quiet --out " +
                      quote(dir / "out"));
  ASSERT_EQ(r.exit_code, 0) << r.out;
  const std::vector<json> log = read_log(dir / "out" / "log.jsonl");
  ASSERT_EQ(log.size(), 2001u);
  const std::vector<std::pair<int, double>> golden = {
      {0, 3.3792125545161387},     {1, 5.193125280425816},     {2, 3.9838873086198174},
      {100, 0.20543620339664484},  {1000, 0.03439222585514923}, {1999, 0.021449328553176356},
      {2000, 0.021867563764263877},
  };
  for (const auto& [k, loss] : golden)
    EXPECT_NEAR(log[k]["loss"].get<double>(), loss, 1e-9 * loss) << "iteration " << k;
  EXPECT_NEAR(log[2000]["max_handle_error_pct"].get<double>(), 0.014840827960305095, 1e-9);
}

TEST(EditConvergence, DefaultConvergesWhereTheReleasedDynamicsCycle) {
  if (!have_elephant()) GTEST_SKIP() << "skipped: data/cgal/meshes/elephant.off missing (scripts/setup.sh --deps-only)";
  // The example as it runs (2000 iterations), the measure and its "no worse".
  constexpr int kExample = 2000;
  // The optimiser alone (both without the fold guard, whose barriers trade a little of the
  // handle error for no folds: tests/e2e/folds_test.cpp).
  const std::vector<json> def = run_elephant("default", {{"fold_guard", false}}, kExample);
  const std::vector<json> adan = run_elephant("adan-ref", {{"optimiser", "adan"}, {"fold_guard", false}}, kExample);
  ASSERT_EQ(def.size(), kExample + 1u);
  ASSERT_EQ(adan.size(), kExample + 1u);
  const double m = median_relative_change(def);
  std::printf("adan_prox: median relative change of L_total over the last 200 of %d iterations: %.3g %%\n", kExample,
              100 * m);
  EXPECT_LT(m, 0.02);
  EXPECT_DOUBLE_EQ(def[1]["lr"].get<double>(), 0.005 * std::pow(10.0, -0.0001));  // geometry-only adan_prox schedule
  EXPECT_DOUBLE_EQ(adan[1]["lr"].get<double>(), 0.005 * std::pow(10.0, -0.0002));  // the released one
  const json& d = def.back();
  const json& a = adan.back();
  EXPECT_LE(d["max_handle_error_pct"].get<double>(), a["max_handle_error_pct"].get<double>());
  EXPECT_LE(d["flipped_faces"].get<int>(), a["flipped_faces"].get<int>());
}

}  // namespace
}  // namespace dragd3d
