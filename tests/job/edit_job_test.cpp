// The library's one edit job: overrides merged into the spec before parsing, the target schedule
// replayed bit for bit, cancellation, and the outputs of a run that writes nothing.
#include "dragd3d/job/edit_job.h"

#include <gtest/gtest.h>

#include <fstream>

#include "dragd3d/core/error.h"
#include "dragd3d/mesh/mesh_io.h"
#include "support/fixtures.h"
#include "support/mesh_gen.h"

namespace dragd3d {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

// A 10×10 grid OBJ and a spec pulling its centre vertex up, in a fresh folder.
struct GridCase {
  fs::path dir;
  json spec;
  explicit GridCase(const std::string& name) : dir(test::temp_dir(name)) {
    Mesh m;
    test::grid_mesh(10, 10, m.V, m.F);
    write_mesh(m, dir / "grid.obj");
    const int centre = 5 * 11 + 5;
    spec = json{{"mesh", "grid.obj"},
                {"prior", "none"},
                {"iterations", 120},
                {"region", {{"sphere", {{"center", {0.5, 0.5, 0}}, {"radius", 0.35}}}}},
                {"handles", {{{"vertex", centre}, {"offset", {0.0, 0.0, 0.2}}}}}};
  }
};

TEST(MergeOverrides, FollowsTheMergePatchRules) {
  const json target = {{"a", 1}, {"w", {{"x", 1}, {"y", 2}}}, {"list", {1, 2, 3}}, {"gone", true}};
  const json patch = {{"a", 2}, {"w", {{"y", 5}, {"z", 6}}}, {"list", {9}}, {"gone", nullptr}, {"new", "n"}};
  const json want = {{"a", 2}, {"w", {{"x", 1}, {"y", 5}, {"z", 6}}}, {"list", {9}}, {"new", "n"}};
  EXPECT_EQ(merge_overrides(target, patch), want);
  EXPECT_EQ(merge_overrides(target, json::object()), target);
}

TEST(EditJobSpec, OverridesAreCheckedByTheSpecParser) {
  const GridCase c("job_overrides");
  EditSpec s = load_edit_spec_json(c.spec, c.dir, "grid.json", {{"iterations", 7}, {"weights", {{"prior", 0.5}}}});
  EXPECT_EQ(s.iterations, 7);
  EXPECT_EQ(s.weight_prior, 0.5);
  EXPECT_EQ(s.weight_user, 50);  // the other weights keep their defaults
  try {
    load_edit_spec_json(c.spec, c.dir, "grid.json", {{"iterations", 0}});
    FAIL() << "iterations 0 accepted";
  } catch (const InvalidInput& e) {
    EXPECT_EQ(std::string(e.what()), "grid.json: iterations = 0 must be positive");
  }
  EXPECT_THROW(load_edit_spec_json(c.spec, c.dir, "grid.json", {{"no_such_key", 1}}), InvalidInput);
  EXPECT_THROW(load_edit_spec_json(c.spec, c.dir, "grid.json", json::array()), InvalidInput);
  // A relative output among the overrides is relative to where the overrides came from.
  s = load_edit_spec_json(c.spec, c.dir, "grid.json", {{"output", "res"}}, "/elsewhere");
  EXPECT_EQ(s.output, fs::path("/elsewhere/res"));
  s = load_edit_spec_json(c.spec, c.dir, "grid.json", {{"output", "res"}});
  EXPECT_EQ(s.output, fs::path("res"));
  s = load_edit_spec_json(c.spec, c.dir, "grid.json");
  EXPECT_EQ(s.output, (c.dir / "out" / "grid").lexically_normal());
}

TEST(EditJobSpec, AFileWithOverridesGivesTheSameSpecAsTheMergedFile) {
  const GridCase c("job_file_overrides");
  std::ofstream(c.dir / "grid.json") << c.spec.dump();
  std::ofstream(c.dir / "merged.json") << merge_overrides(c.spec, {{"iterations", 33}, {"seed", 4}}).dump();
  const EditSpec a = load_edit_spec(c.dir / "grid.json", {{"iterations", 33}, {"seed", 4}});
  const EditSpec b = load_edit_spec(c.dir / "merged.json");
  EXPECT_EQ(a.iterations, 33);
  EXPECT_EQ(a.seed, 4u);
  EXPECT_EQ(a.spec_path, c.dir / "grid.json");
  EXPECT_EQ(a.name, "grid.json");
  EXPECT_EQ(a.handles.size(), b.handles.size());
  EXPECT_EQ(a.iterations, b.iterations);
}

EditJobOptions in_memory() {
  EditJobOptions o;
  o.write_outputs = false;
  o.quiet = true;
  return o;
}

TEST(EditJob, ATargetScheduleReplaysALiveTargetChangeBitForBit) {
  const GridCase c("job_schedule");
  const EditSpec spec = load_edit_spec_json(c.spec, c.dir, "grid.json");
  // Live: the front end moves the target before iteration 40.
  EditJob live(spec, in_memory());
  const Eigen::Vector3d moved = live.resolved().settings.handles[0].target + Eigen::Vector3d(0.1, 0, -0.05);
  EditJobHooks hooks;
  int64_t applied_at = -1;
  hooks.new_targets = [&]() -> std::optional<std::vector<Eigen::Vector3d>> {
    if (live.edit().iteration() != 40) return std::nullopt;
    applied_at = live.edit().iteration();
    return std::vector<Eigen::Vector3d>{moved};
  };
  const EditJobResult a = live.run(hooks);
  ASSERT_EQ(applied_at, 40);
  // Replayed from the spec.
  EditSpec replay = spec;
  replay.target_schedule = {{40, {moved}}};
  EditJob b(replay, in_memory());
  const EditJobResult rb = b.run();
  EXPECT_EQ(rb.vertices, a.vertices) << "the replay is not bit-identical";
  // Without the change the result differs (the schedule did something).
  EditJob plain(spec, in_memory());
  EXPECT_NE(plain.run().vertices, a.vertices);
  // The schedule survives the resolved spec (what the server saves).
  const EditSpec again = load_edit_spec_json(resolved_spec_json(replay, b.resolved()), c.dir, "resolved.json");
  ASSERT_EQ(again.target_schedule.size(), 1u);
  EXPECT_EQ(again.target_schedule[0].iteration, 40);
  EXPECT_EQ(again.target_schedule[0].targets[0], moved);
}

TEST(EditJob, ScheduleEntriesAreChecked) {
  const GridCase c("job_schedule_errors");
  json bad = c.spec;
  bad["target_schedule"] = {{{"iteration", 5}, {"targets", {{0, 0, 0}, {1, 1, 1}}}}};
  EXPECT_THROW(load_edit_spec_json(bad, c.dir, "grid.json"), InvalidInput);  // two targets, one handle
  bad["target_schedule"] = {{{"iteration", 5}, {"targets", {{0, 0, 0}}}}, {{"iteration", 5}, {"targets", {{0, 0, 0}}}}};
  EXPECT_THROW(load_edit_spec_json(bad, c.dir, "grid.json"), InvalidInput);  // not increasing
  bad["target_schedule"] = {{{"iteration", -1}, {"targets", {{0, 0, 0}}}}};
  EXPECT_THROW(load_edit_spec_json(bad, c.dir, "grid.json"), InvalidInput);
}

TEST(EditJob, CancellingStopsAfterTheCurrentIterationAndWritesNothing) {
  GridCase c("job_cancel");
  const EditSpec spec = load_edit_spec_json(c.spec, c.dir, "grid.json");
  EditJob job(spec, in_memory());
  EditJobHooks hooks;
  int seen = 0;
  hooks.on_iteration = [&](Edit&, const LossTerms& t, const json& line) {
    EXPECT_EQ(line["iteration"], t.iteration);
    ++seen;
  };
  hooks.cancelled = [&] { return seen >= 10; };
  const EditJobResult r = job.run(hooks);
  EXPECT_TRUE(r.partial);
  EXPECT_EQ(r.iterations_done, 10);
  EXPECT_EQ(r.summary["iterations_done"], 10);
  EXPECT_EQ(r.summary["partial"], true);
  EXPECT_FALSE(fs::exists(spec.output)) << "a job without outputs wrote " << spec.output;
  EXPECT_THROW(job.run(), InvalidInput);  // once
}

TEST(EditJob, BadInputFailsBeforeAnythingIsWritten) {
  GridCase c("job_bad");
  json bad = c.spec;
  bad["handles"][0]["vertex"] = 5;  // a corner of the grid: outside the sphere region
  const EditSpec spec = load_edit_spec_json(bad, c.dir, "grid.json");
  EXPECT_THROW(EditJob(spec, EditJobOptions{}), InvalidInput);
  EXPECT_FALSE(fs::exists(spec.output));
}

}  // namespace
}  // namespace dragd3d
