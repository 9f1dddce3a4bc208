// Issue 38 rows 2 and 7: Ctrl-C and SIGTERM are honoured within 2 s, also inside one long
// iteration (the stop flag is checked between network blocks and render passes, core/interrupt.h),
// and the partial outputs and report.html are written with no *.tmp-* left; `batch` passes the
// signal on to its children, waits for them and writes the summary of what finished, also when
// started in the background by a script (SIGINT inherited as ignored). Real processes, real
// signals.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <fcntl.h>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <vector>

#include "edit_cli_util.h"
#include "support/fixtures.h"

namespace dragd3d {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using test::read_log;
using test::read_text;
using Clock = std::chrono::steady_clock;

fs::path chair_spec() {
  return test::shared_dir().empty() ? fs::path() : test::shared_dir() / "cases" / "chair" / "edit.json";
}
fs::path tiny_sd2() {
  return test::golden_sd_dir().empty() ? fs::path() : test::golden_sd_dir() / "models" / "tiny-sd2";
}

struct Started {
  pid_t pid = -1;
  fs::path output;  // its stdout and stderr
};

/// Starts `dragd3d ARGS...` in its own process group; `ignore_sigint`: as a script's background
/// job starts (SIGINT ignored, inherited through exec).
Started start(const std::vector<std::string>& args, const fs::path& output, bool ignore_sigint = false) {
  std::vector<std::string> argv{test::dragd3d_binary().string()};
  argv.insert(argv.end(), args.begin(), args.end());
  Started s;
  s.output = output;
  s.pid = ::fork();
  if (s.pid == 0) {
    ::setpgid(0, 0);
    if (ignore_sigint) ::signal(SIGINT, SIG_IGN);
    const int fd = ::open(output.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    ::dup2(fd, 1);
    ::dup2(fd, 2);
    std::vector<char*> p;
    for (auto& a : argv) p.push_back(a.data());
    p.push_back(nullptr);
    ::execv(p[0], p.data());
    ::_exit(127);
  }
  return s;
}

/// Waits up to `seconds` for `pid`; its exit code (128 + signal when killed), or -1 after the
/// time (the process is then killed).
int wait_exit(pid_t pid, double seconds) {
  const auto until = Clock::now() + std::chrono::duration<double>(seconds);
  int status = 0;
  while (Clock::now() < until) {
    if (::waitpid(pid, &status, WNOHANG) == pid)
      return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ::kill(-pid, SIGKILL);
  ::waitpid(pid, &status, 0);
  return -1;
}

bool wait_for(const std::function<bool()>& ready, double seconds) {
  const auto until = Clock::now() + std::chrono::duration<double>(seconds);
  while (Clock::now() < until) {
    if (ready()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return false;
}

bool has_temporary(const fs::path& dir) {
  for (const auto& e : fs::recursive_directory_iterator(dir))
    if (e.path().filename().string().find(".tmp-") != std::string::npos) return true;
  return false;
}

bool log_temporary_exists(const fs::path& out) {
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(out, ec))
    if (e.path().filename().string().rfind("log.jsonl.tmp-", 0) == 0) return true;
  return false;
}

// One DDS iteration with tiny-sd2 at --res 512 with 4 views takes 10-20 s on this machine's CPU
// (its UNet batch of 32 at 64×64 latents); the signal is sent inside the first one.
void interrupt_inside_an_iteration(int sig, int expected_exit) {
  DRAGD3D_REQUIRE_DATA(chair_spec(), "chair case");
  DRAGD3D_REQUIRE_DATA(tiny_sd2(), "golden tiny-sd2 model");
  const fs::path dir = test::temp_dir("interrupt-edit"), out = dir / "out";
  const Started s = start({"edit", chair_spec().string(), "--model", tiny_sd2().string(), "--res", "512", "--views",
                           "4", "--iterations", "3", "--out", out.string()},
                          dir / "stdout.txt");
  ASSERT_TRUE(wait_for([&] { return log_temporary_exists(out); }, 120)) << read_text(s.output);
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));  // inside iteration 0
  ASSERT_FALSE(fs::exists(out / "log.jsonl")) << "the run ended within 1.5 s: the test needs a longer iteration";
  const auto t0 = Clock::now();
  ::kill(s.pid, sig);
  const int code = wait_exit(s.pid, 60);
  const double seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  ASSERT_EQ(code, expected_exit) << read_text(s.output);
  EXPECT_LT(seconds, 2.0) << "from the signal to the exit, partial outputs written; " << read_text(s.output);
  const auto log = read_log(out / "log.jsonl");
  ASSERT_EQ(log.size(), 1u) << "only the summary line: no iteration had finished";
  EXPECT_TRUE(log.back()["partial"].get<bool>());
  EXPECT_EQ(log.back()["iterations_done"].get<int>(), 0);
  for (const char* f : {"mesh.obj", "spec.resolved.json", "report.html", "before_after.png"})
    EXPECT_TRUE(fs::exists(out / f)) << f;
  EXPECT_FALSE(has_temporary(dir)) << "a *.tmp-* file was left";
}

TEST(Interrupt, CtrlCInsideOneLongIterationStopsWithinTwoSecondsAndWritesThePartialResult) {
  interrupt_inside_an_iteration(SIGINT, 130);
}

TEST(Interrupt, SigtermInsideOneLongIterationLeavesNoTemporaryFile) { interrupt_inside_an_iteration(SIGTERM, 143); }

// Started as a script's background job (SIGINT inherited as ignored), edit still stops on SIGINT
// and writes its partial result, as it always did.
TEST(Interrupt, EditStartedInTheBackgroundStillHandlesSigint) {
  DRAGD3D_REQUIRE_DATA(test::cgal_mesh_dir(), "CGAL meshes");
  const fs::path dir = test::temp_dir("interrupt-serve");
  // `edit --prior none` with an unreachable number of iterations polls between iterations: exit 130.
  const Started s = start({"edit", (test::source_dir() / "examples/elephant_trunk.json").string(), "--iterations",
                           "100000000", "--no-renders", "--out", (dir / "out").string()},
                          dir / "stdout.txt", true);  // started as a script's background job
  ASSERT_TRUE(wait_for([&] { return log_temporary_exists(dir / "out"); }, 60)) << read_text(s.output);
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  ::kill(s.pid, SIGINT);
  EXPECT_EQ(wait_exit(s.pid, 10), 130) << read_text(s.output);
  EXPECT_FALSE(has_temporary(dir));
}

// txt2img polls the same check points inside the networks: 500 steps at 512² do not end in the
// test's time, and SIGINT ends the command within 2 s with exit 130 and no PNG.
TEST(Interrupt, Txt2imgStopsWithinTwoSecondsAndWritesNoImage) {
  DRAGD3D_REQUIRE_DATA(tiny_sd2(), "golden tiny-sd2 model");
  const fs::path dir = test::temp_dir("interrupt-txt2img");
  const Started s = start({"txt2img", "--model", tiny_sd2().string(), "--prompt", "a chair", "--steps", "500",
                           "--size", "512", "--out", (dir / "out.png").string()},
                          dir / "stdout.txt");
  ASSERT_TRUE(wait_for([&] { return read_text(s.output).find("step 1/") != std::string::npos; }, 60))
      << read_text(s.output);
  const auto t0 = Clock::now();
  ::kill(s.pid, SIGINT);
  const int code = wait_exit(s.pid, 60);
  EXPECT_LT(std::chrono::duration<double>(Clock::now() - t0).count(), 2.0) << read_text(s.output);
  EXPECT_EQ(code, 130) << read_text(s.output);
  EXPECT_NE(read_text(s.output).find("dragd3d: interrupted"), std::string::npos) << read_text(s.output);
  EXPECT_FALSE(fs::exists(dir / "out.png"));
  EXPECT_FALSE(has_temporary(dir));
}

json geometry_spec(int iterations) {
  return json{{"mesh", (test::cgal_mesh_dir() / "elephant.off").string()},
              {"handles", json::array({json{{"vertex", 691}, {"offset", {0, -0.12, 0.12}}}})},
              {"region", {{"sphere", {{"center", {0.184, 0.5, 0.089}}, {"radius", 0.35}}}}},
              {"prior", "none"},
              {"iterations", iterations},
              {"preview_every", 0}};
}

/// A batch of a short case (done at once) and two long ones, 3 at a time, interrupted once the
/// long runs are going: `to_group` sends the signal to the process group (Ctrl-C in a terminal),
/// else to batch alone; `background`: batch starts with SIGINT ignored, as from a script.
void interrupt_batch(bool to_group, bool background) {
  DRAGD3D_REQUIRE_DATA(test::cgal_mesh_dir(), "CGAL meshes");
  const fs::path dir = test::temp_dir("interrupt-batch"), out = dir / "out";
  std::ofstream(dir / "short.json") << geometry_spec(5).dump();
  std::ofstream(dir / "long.json") << geometry_spec(100000000).dump();
  std::ofstream(dir / "m.json") << json{{"cases", json::array({json{{"name", "short"}, {"spec", "short.json"}},
                                                                json{{"name", "long1"}, {"spec", "long.json"}},
                                                                json{{"name", "long2"}, {"spec", "long.json"}}})},
                                        {"methods", json::array({"dragd3d"})}}
                                       .dump();
  const Started s = start({"batch", (dir / "m.json").string(), "--out", out.string(), "--jobs", "3", "--threads", "1"},
                          dir / "stdout.txt", background);
  const auto running = [&] {
    return fs::exists(out / "short/dragd3d/run.json") && log_temporary_exists(out / "long1/dragd3d") &&
           log_temporary_exists(out / "long2/dragd3d");
  };
  ASSERT_TRUE(wait_for(running, 120)) << read_text(s.output);
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  const auto t0 = Clock::now();
  ::kill(to_group ? -s.pid : s.pid, SIGINT);
  const int code = wait_exit(s.pid, 30);
  const double seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  ASSERT_EQ(code, 130) << "batch did not stop on SIGINT; " << read_text(s.output);
  EXPECT_LT(seconds, 5.0) << read_text(s.output);
  // Every child has ended too (none left in the group).
  EXPECT_EQ(::kill(-s.pid, 0), -1) << "a child of batch is still running";
  const json summary = json::parse(read_text(out / "summary.json"));
  std::map<std::string, std::string> status;
  for (const auto& r : summary["runs"]) status[r["case"]] = r["status"];
  EXPECT_EQ(status["short"], "done");
  EXPECT_EQ(status["long1"], "interrupted");
  EXPECT_EQ(status["long2"], "interrupted");
  for (const char* c : {"long1", "long2"}) {
    const auto log = read_log(out / c / "dragd3d" / "log.jsonl");
    ASSERT_FALSE(log.empty()) << c;
    EXPECT_TRUE(log.back()["partial"].get<bool>()) << c;
    EXPECT_TRUE(fs::exists(out / c / "dragd3d" / "elephant.off")) << c;
  }
  EXPECT_TRUE(fs::exists(out / "summary.html"));
  EXPECT_FALSE(has_temporary(dir)) << "a *.tmp-* file was left";
  EXPECT_NE(read_text(s.output).find("interrupted: waiting for 2 running run(s)"), std::string::npos)
      << read_text(s.output);
}

TEST(Interrupt, BatchPassesCtrlCToItsChildrenWaitsAndWritesTheSummary) { interrupt_batch(true, false); }
TEST(Interrupt, BatchAloneSignalledStopsItsChildren) { interrupt_batch(false, false); }
TEST(Interrupt, BatchStartedInTheBackgroundByAScriptStillHandlesSigint) { interrupt_batch(false, true); }

}  // namespace
}  // namespace dragd3d
