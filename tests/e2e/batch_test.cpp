// `dragd3d batch` locally (issue 16): a manifest whose third case has a bad spec finishes the
// others, lists the bad one first with its one-line error and exits non-zero, and a second call
// after the fix runs only that case; a killed run is redone, a finished one never; bad manifests
// fail with a message naming the field and write nothing; the Slurm scripts list only the runs
// that still need work; the ablation grid's manifest.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <thread>

#include "edit_cli_util.h"
#include "support/fixtures.h"

namespace dragd3d {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using test::quote;
using test::read_text;

fs::path data_meshes() { return test::cgal_mesh_dir(); }

test::CommandResult batch(const std::string& args) {
  return test::run_command(quote(test::dragd3d_binary()) + " batch " + args);
}

// A geometry-only spec on a CGAL demo mesh: a vertex dragged, a sphere region around it.
json spec_on(const std::string& mesh, int vertex, const std::vector<double>& centre, double radius,
             const std::vector<double>& offset, int iterations) {
  return json{{"mesh", (data_meshes() / mesh).string()},
              {"handles", json::array({json{{"vertex", vertex}, {"offset", offset}}})},
              {"region", {{"sphere", {{"center", centre}, {"radius", radius}}}}},
              {"prior", "none"},
              {"iterations", iterations},
              {"preview_every", 0}};
}

void write_json(const fs::path& p, const json& j) {
  fs::create_directories(p.parent_path());
  std::ofstream(p) << j.dump(1);
}

fs::path fresh_dir(const std::string& name) {
  const fs::path d = fs::path(testing::TempDir()) / ("batch_" + name);
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

class Batch : public ::testing::Test {
 protected:
  void SetUp() override {
    if (data_meshes().empty() || !fs::exists(data_meshes() / "elephant.off"))
      GTEST_SKIP() << "the CGAL demo meshes are missing (scripts/setup.sh extracts them to data/)";
  }
};

TEST_F(Batch, BadThirdCaseFailsAloneAndOnlyItRerunsAfterTheFix) {
  const fs::path d = fresh_dir("bad_case");
  write_json(d / "elephant.json", spec_on("elephant.off", 691, {0.184, 0.5, 0.089}, 0.35, {0, -0.12, 0.12}, 2000));
  write_json(d / "femur.json", spec_on("femur.off", 3624, {-0.03, 0.1, 0.5}, 0.75, {0, 0, 0.15}, 200));
  json bad = spec_on("cow.off", 100, {0.3, 0.3, 0}, 0.2, {0, 0.05, 0}, 200);
  bad["handles"][0]["vertex"] = 99999;  // the cow has 2904 vertices
  write_json(d / "cow.json", bad);
  write_json(d / "manifest.json",
             json{{"cases", json::array({json{{"spec", "elephant.json"}, {"overrides", {{"iterations", 200}}}},
                                         json{{"spec", "femur.json"}}, json{{"name", "cow"}, {"spec", "cow.json"}}})},
                  {"methods", json::array({"dragd3d", "arap", json{{"name", "vertex"}, {"overrides", {{"parameterisation", "vertex"}}}}})}});
  const fs::path out = d / "out";
  const auto r1 = batch(quote(d / "manifest.json") + " --out " + quote(out) + " --jobs 2");
  EXPECT_NE(r1.exit_code, 0) << r1.out;
  const json s1 = json::parse(read_text(out / "summary.json"));
  ASSERT_EQ(s1["runs"].size(), 9u);
  for (int i = 0; i < 3; ++i) {  // the bad case first, each with its one-line error naming the field
    const json& r = s1["runs"][i];
    EXPECT_EQ(r["case"], "cow") << r.dump();
    EXPECT_EQ(r["status"], "failed");
    const std::string e = r["error"];
    EXPECT_NE(e.find("cow.json"), std::string::npos) << e;
    EXPECT_NE(e.find("handles[0]"), std::string::npos) << e;
    EXPECT_EQ(e.find('\n'), std::string::npos) << e;
  }
  for (int i = 3; i < 9; ++i) {
    const json& r = s1["runs"][i];
    EXPECT_EQ(r["status"], "done") << r.dump();
    EXPECT_TRUE(fs::exists(out / r["output"].get<std::string>()));
    EXPECT_EQ(r["metrics"]["outside_region"]["moved"], 0);  // nothing outside the region moves
    EXPECT_TRUE(r["metrics"]["handle_error"]["max_pct"].is_number());
  }
  EXPECT_EQ(s1["runs"][3]["case"], "elephant");
  EXPECT_EQ(s1["runs"][3]["metrics"]["handle_error"]["handles"], 1);
  // The manifest's override reached the run: 200 iterations, not the spec's 2000.
  EXPECT_EQ(json::parse(read_text(out / "elephant" / "dragd3d" / "run.json"))["iterations"], 200);
  // What `dragd3d edit` writes, plus the batch's own files.
  for (const char* f : {"elephant.off", "log.jsonl", "spec.resolved.json", "report.html", "after.png", "metrics.json",
                        "thumbnail.png", "run.json"})
    EXPECT_TRUE(fs::exists(out / "elephant" / "dragd3d" / f)) << f;
  const std::string html = read_text(out / "summary.html");
  const size_t failures = html.find("Not done"), table = html.find("<table");
  ASSERT_NE(failures, std::string::npos);
  EXPECT_LT(failures, table);
  EXPECT_NE(html.find("handles[0]"), std::string::npos);
  EXPECT_NE(read_text(out / "summary.csv").find("cow,dragd3d,failed"), std::string::npos);

  // Unchanged: nothing reruns, the failure stays.
  std::map<std::string, std::string> markers;
  for (const json& r : s1["runs"])
    markers[r["case"].get<std::string>() + "/" + r["method"].get<std::string>()] =
        read_text(out / r["case"].get<std::string>() / r["method"].get<std::string>() / "run.json");
  const auto r2 = batch(quote(d / "manifest.json") + " --out " + quote(out));
  EXPECT_NE(r2.exit_code, 0);
  EXPECT_NE(r2.out.find("0 to run"), std::string::npos) << r2.out;
  EXPECT_NE(r2.out.find("--retry-failed"), std::string::npos) << r2.out;

  // Fixed: only the cow's three runs run.
  bad["handles"][0]["vertex"] = 100;
  write_json(d / "cow.json", bad);
  const auto r3 = batch(quote(d / "manifest.json") + " --out " + quote(out));
  EXPECT_EQ(r3.exit_code, 0) << r3.out;
  EXPECT_NE(r3.out.find("3 to run"), std::string::npos) << r3.out;
  const json s3 = json::parse(read_text(out / "summary.json"));
  for (const json& r : s3["runs"]) {
    EXPECT_EQ(r["status"], "done") << r.dump();
    const std::string key = r["case"].get<std::string>() + "/" + r["method"].get<std::string>();
    const std::string now = read_text(out / r["case"].get<std::string>() / r["method"].get<std::string>() / "run.json");
    if (r["case"] == "cow")
      EXPECT_NE(now, markers[key]) << key;
    else
      EXPECT_EQ(now, markers[key]) << key << " was redone";
  }
  // --force redoes everything.
  const auto r4 = batch(quote(d / "manifest.json") + " --out " + quote(out) + " --force --quiet");
  EXPECT_EQ(r4.exit_code, 0) << r4.out;
  EXPECT_NE(read_text(out / "femur" / "arap" / "run.json"), markers["femur/arap"]);
}

TEST_F(Batch, KilledRunIsIncompleteAndRedone) {
  const fs::path d = fresh_dir("killed");
  write_json(d / "elephant.json", spec_on("elephant.off", 691, {0.184, 0.5, 0.089}, 0.35, {0, -0.12, 0.12}, 200000));
  write_json(d / "m.json", json{{"cases", json::array({json{{"spec", "elephant.json"}}})}, {"methods", json::array({"dragd3d"})}});
  const fs::path out = d / "out";
  const pid_t pid = ::fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    const std::string bin = test::dragd3d_binary().string(), m = (d / "m.json").string(), o = out.string();
    ::execl(bin.c_str(), bin.c_str(), "batch", m.c_str(), "--out", o.c_str(), "--index", "0", "--quiet", nullptr);
    ::_exit(127);
  }
  const fs::path started = out / "elephant" / "dragd3d" / "run.started";
  for (int i = 0; i < 300 && !fs::exists(started); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  ASSERT_TRUE(fs::exists(started));
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  ::kill(pid, SIGKILL);
  int status = 0;
  ::waitpid(pid, &status, 0);
  ASSERT_TRUE(WIFSIGNALED(status));
  const auto c = batch(quote(d / "m.json") + " --out " + quote(out) + " --collect");
  EXPECT_NE(c.exit_code, 0);
  const json s = json::parse(read_text(out / "summary.json"));
  EXPECT_EQ(s["runs"][0]["status"], "incomplete");
  EXPECT_FALSE(fs::exists(out / "elephant" / "dragd3d" / "run.json"));
  const auto r = batch(quote(d / "m.json") + " --out " + quote(out) + " --iterations 100");
  EXPECT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(r.out.find("1 to run"), std::string::npos) << r.out;
  EXPECT_EQ(json::parse(read_text(out / "summary.json"))["runs"][0]["status"], "done");
  EXPECT_FALSE(fs::exists(started));
}

TEST_F(Batch, BadManifestsNameTheFieldAndWriteNothing) {
  const fs::path d = fresh_dir("bad_manifest");
  write_json(d / "ok.json", spec_on("elephant.off", 691, {0.184, 0.5, 0.089}, 0.35, {0, -0.12, 0.12}, 10));
  const std::pair<json, std::string> cases[] = {
      {json{{"cases", json::array({json{{"spec", "ok.json"}}})}, {"methods", json::array({"dragd3d"})}, {"extra", 1}},
       "unknown key \"extra\""},
      {json{{"cases", json::array({json{{"spec", "ok.json"}}, json{{"spec", "ok.json"}}})}, {"methods", json::array({"arap"})}},
       "cases[1].name = \"ok\" is used by an earlier case"},
      {json{{"cases", json::array({json{{"spec", "ok.json"}}})}, {"methods", json::array({"apap"})}},
       "methods[0] = \"apap\""},
      {json{{"cases", json::array({json{{"spec", "ok.json"}, {"name", "../up"}}})}, {"methods", json::array({"arap"})}},
       "cases[0].name = \"../up\""},
      {json{{"cases", json::array()}, {"methods", json::array({"arap"})}}, "cases must be a non-empty array"},
  };
  for (const auto& [manifest, message] : cases) {
    write_json(d / "m.json", manifest);
    const auto r = batch(quote(d / "m.json") + " --out " + quote(d / "out"));
    EXPECT_NE(r.exit_code, 0) << manifest.dump();
    EXPECT_NE(r.out.find(message), std::string::npos) << r.out;
    EXPECT_NE(r.out.find("m.json"), std::string::npos) << r.out;
    EXPECT_FALSE(fs::exists(d / "out")) << manifest.dump();
  }
  write_json(d / "m.json", json{{"cases", json::array({json{{"spec", "ok.json"}}})}, {"methods", json::array({"arap"})}});
  const auto r = batch(quote(d / "m.json") + " --out " + quote(d / "out") + " --index 1");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.out.find("run index 1 is out of range (the manifest has 1 runs: 0 to 0)"), std::string::npos) << r.out;
}

TEST_F(Batch, SlurmScriptsListOnlyTheRunsThatNeedWork) {
  const fs::path d = fresh_dir("slurm_scripts");
  write_json(d / "a.json", spec_on("elephant.off", 691, {0.184, 0.5, 0.089}, 0.35, {0, -0.12, 0.12}, 20));
  write_json(d / "b.json", spec_on("femur.off", 3624, {-0.03, 0.1, 0.5}, 0.75, {0, 0, 0.15}, 20));
  write_json(d / "m.json", json{{"cases", json::array({json{{"spec", "a.json"}}, json{{"spec", "b.json"}}})},
                                {"methods", json::array({"dragd3d", "arap"})}});
  const fs::path out = d / "out";
  const auto bad = batch(quote(d / "m.json") + " --out " + quote(out) + " --slurm --time 2h");
  EXPECT_NE(bad.exit_code, 0);
  EXPECT_NE(bad.out.find("--time = \"2h\""), std::string::npos) << bad.out;
  const auto w = batch(quote(d / "m.json") + " --out " + quote(out) +
                       " --slurm --partition gpu --gpus-per-task 1 --time 01:30:00 --max-parallel 3 --iterations 20");
  ASSERT_EQ(w.exit_code, 0) << w.out;
  std::string s = read_text(out / "batch.sbatch");
  EXPECT_NE(s.find("#SBATCH --array=0-3%3\n"), std::string::npos) << s;
  EXPECT_NE(s.find("#SBATCH --partition=gpu\n"), std::string::npos) << s;
  EXPECT_NE(s.find("#SBATCH --gpus-per-task=1\n"), std::string::npos) << s;
  EXPECT_NE(s.find("#SBATCH --time=01:30:00\n"), std::string::npos) << s;
  EXPECT_NE(s.find("--index \"$SLURM_ARRAY_TASK_ID\""), std::string::npos) << s;
  EXPECT_NE(s.find("'--iterations' '20'"), std::string::npos) << s;
  EXPECT_NE(read_text(out / "collect.sbatch").find("--collect"), std::string::npos);
  EXPECT_NE(read_text(out / "submit.sh").find("--dependency=afterany:"), std::string::npos);
  // Runs 1 and 2 done (what array tasks 1 and 2 would do): the next array lists 0 and 3.
  for (const char* i : {"1", "2"}) {
    const auto t = batch(quote(d / "m.json") + " --out " + quote(out) + " --index " + i + " --iterations 20");
    ASSERT_EQ(t.exit_code, 0) << t.out;
  }
  const auto again = batch(quote(d / "m.json") + " --out " + quote(out) + " --slurm --iterations 20");
  ASSERT_EQ(again.exit_code, 0) << again.out;
  s = read_text(out / "batch.sbatch");
  EXPECT_NE(s.find("#SBATCH --array=0,3\n"), std::string::npos) << s;
  EXPECT_FALSE(fs::exists(out / "summary.json"));  // the summary is the collect step's
}

TEST_F(Batch, DevicesGiveEachPriorRunOneGpu) {
  // Two runs with a prior and --devices 0,1: each runs on its own device (`device: cuda:K`).
  // Without a GPU the runs fail, and their one-line errors name the device each was given.
  const fs::path model = test::shared_dir().empty() ? fs::path() : test::shared_dir() / "golden/sd/models/tiny-sd2";
  DRAGD3D_REQUIRE_DATA(model, "golden tiny-sd2 model");
  const fs::path d = fresh_dir("devices");
  json spec = spec_on("elephant.off", 691, {0.184, 0.5, 0.089}, 0.35, {0, -0.12, 0.12}, 2);
  spec["prior"] = "dds";
  spec["model"] = model.string();
  spec["resolution"] = 32;
  write_json(d / "a.json", spec);
  write_json(d / "b.json", spec);
  write_json(d / "m.json", json{{"cases", json::array({json{{"spec", "a.json"}}, json{{"spec", "b.json"}}})},
                                {"methods", json::array({"dragd3d"})}});
  const auto r = batch(quote(d / "m.json") + " --out " + quote(d / "out") + " --devices 0,1");
  EXPECT_NE(r.out.find("2 to run (2 with a prior)"), std::string::npos) << r.out;
  const json s = json::parse(read_text(d / "out" / "summary.json"));
  std::set<std::string> devices;
  for (const json& run : s["runs"]) {
    if (run["status"] == "done") {  // a CUDA build on a machine with two GPUs
      devices.insert(json::parse(read_text(d / "out" / run["case"].get<std::string>() / "dragd3d" /
                                           "spec.resolved.json"))["device"]);
    } else {
      const std::string e = run["error"];
      devices.insert(e.find("cuda:0") != std::string::npos ? "cuda:0" : e.find("cuda:1") != std::string::npos ? "cuda:1" : e);
    }
  }
  EXPECT_EQ(devices, (std::set<std::string>{"cuda:0", "cuda:1"})) << s.dump(1);
  const auto bad = batch(quote(d / "m.json") + " --out " + quote(d / "out2") + " --devices 0,x");
  EXPECT_NE(bad.exit_code, 0);
  EXPECT_NE(bad.out.find("--devices = \"0,x\""), std::string::npos) << bad.out;
}

TEST_F(Batch, ExampleManifestReads) {
  // --collect reads the manifest and the runs' markers only: here every run is pending.
  const fs::path d = fresh_dir("example_manifest");
  const auto r = batch(quote(test::source_dir() / "examples" / "batch.json") + " --out " + quote(d) + " --collect");
  EXPECT_EQ(r.exit_code, 1) << r.out;
  const json s = json::parse(read_text(d / "summary.json"));
  EXPECT_EQ(s["cases"], (json{"elephant_trunk", "armadillo_arm", "femur_stretch"}));
  EXPECT_EQ(s["methods"], (json{"dragd3d", "arap"}));
  EXPECT_EQ(s["counts"]["pending"], 6);
}

TEST_F(Batch, AblationGridManifest) {
  const fs::path d = fresh_dir("ablations");
  write_json(d / "specs" / "trunk.json", spec_on("elephant.off", 691, {0.184, 0.5, 0.089}, 0.35, {0, -0.12, 0.12}, 10));
  const auto r = batch("--ablations " + quote(d / "specs" / "trunk.json") + " --out " + quote(d / "out") + " --manifest-only");
  ASSERT_EQ(r.exit_code, 0) << r.out;
  const json m = json::parse(read_text(d / "out" / "ablations.json"));
  EXPECT_EQ(m["cases"][0]["spec"], "../specs/trunk.json");
  EXPECT_EQ(m["cases"][0]["name"], "trunk");
  std::vector<std::string> names;
  for (const json& x : m["methods"]) names.push_back(x.is_string() ? x.get<std::string>() : x["name"].get<std::string>());
  EXPECT_EQ(names, (std::vector<std::string>{"dragd3d", "no_jacobian", "fixed_views", "sds", "no_texture",
                                             "no_regulariser", "no_prior", "arap"}));
  EXPECT_EQ(m["methods"][1]["overrides"]["parameterisation"], "vertex");
  EXPECT_EQ(m["methods"][2]["overrides"]["view_sampling"], "fixed");
  EXPECT_EQ(m["methods"][4]["overrides"]["texture"], false);
  EXPECT_EQ(m["methods"][5]["overrides"]["regulariser"], false);
  EXPECT_FALSE(fs::exists(d / "out" / "summary.json"));
}

}  // namespace
}  // namespace dragd3d
