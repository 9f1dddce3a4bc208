// Adaptive threads (core/threads.h) under a real competing process: a child that keeps one core
// busy makes the count drop to the cores left free, and its end gives them back; the dragd3d
// executable does it on its own and says so, and log.jsonl records the count of each iteration.
// A geometry-only result does not depend on the count (the prior's does: docs/edit.md).
// These tests measure the machine, so CTest runs them alone (RUN_SERIAL, tests/CMakeLists.txt);
// one that needs a quiet machine measures the other processes' load first and skips, saying so,
// when they keep a core busy (the suite passes while another process keeps a core busy).
#include <gtest/gtest.h>
#include <sched.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <time.h>

#include <chrono>
#include <cstdio>
#include <fstream>
#include <iterator>
#include <string>
#include <thread>
#include <vector>
#include <algorithm>
#include <cstdlib>

#include "dragd3d/core/threads.h"
#include "support/fixtures.h"

namespace dragd3d {
namespace {

int cpus_in_mask() {
  cpu_set_t mask;
  CPU_ZERO(&mask);
  return sched_getaffinity(0, sizeof mask, &mask) == 0 ? CPU_COUNT(&mask) : 1;
}

/// A child process that spins on one core until it is killed.
struct BusyChild {
  pid_t pid = -1;
  BusyChild() {
    pid = fork();
    if (pid == 0) {
      volatile unsigned long spins = 0;
      for (;;) spins = spins + 1u;
    }
  }
  void stop() {
    if (pid > 0) kill(pid, SIGKILL), waitpid(pid, nullptr, 0);
    pid = -1;
  }
  ~BusyChild() { stop(); }
};

/// The cores of this process's affinity mask that other processes kept busy during `seconds`
/// (/proc/stat's busy time minus this process's own CPU time, as adapt_threads measures it).
double cores_busy_with_other_processes(double seconds) {
  cpu_set_t mask;
  CPU_ZERO(&mask);
  std::vector<int> cpus;
  if (sched_getaffinity(0, sizeof mask, &mask) == 0)
    for (int c = 0; c < CPU_SETSIZE; ++c)
      if (CPU_ISSET(c, &mask)) cpus.push_back(c);
  const double tck = static_cast<double>(sysconf(_SC_CLK_TCK));
  auto sample = [&](double& own) {
    std::ifstream in("/proc/stat");
    const std::string text((std::istreambuf_iterator<char>(in)), {});
    timespec ts{};
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    own = (static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec)) * tck;
    return parse_proc_stat(text, cpus);
  };
  double own0 = 0, own1 = 0;
  const CpuTicks a = sample(own0);
  std::this_thread::sleep_for(std::chrono::duration<double>(seconds));
  const CpuTicks b = sample(own1);
  const double total = b.total - a.total;
  if (total <= 0) return 0;
  return std::clamp((b.busy - a.busy - (own1 - own0)) / total, 0.0, 1.0) * static_cast<double>(cpus.size());
}

/// The load above which adapt_threads gives a thread up (threads_for_free_cores: a core counts
/// from 0.6 free), less a margin.
constexpr double kQuietLoad = 0.3;

std::string cores(double x) {
  char b[32];
  std::snprintf(b, sizeof b, "%.2f", x);
  return b;
}

int g_count = 0;
int get_count() { return g_count; }
void set_count(int n) { g_count = n; }

/// Calls adapt_threads() every 10 ms until the count is `want` or `seconds` passed.
bool wait_for_count(int want, double seconds) {
  const auto until = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
  while (std::chrono::steady_clock::now() < until) {
    adapt_threads();
    if (g_count == want) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return false;
}

TEST(AdaptiveThreadsUnderLoad, ABusyCoreIsGivenUpAndTakenBack) {
  const int n = cpus_in_mask();
  if (n < 2) GTEST_SKIP() << "needs two CPUs or more in the affinity mask, has " << n;
  ::unsetenv("DRAGD3D_THREADS");
  ::unsetenv("DRAGD3D_ADAPTIVE_THREADS");
  // It needs a quiet machine: measured first, as adapt_threads measures it.
  if (const double others = cores_busy_with_other_processes(1.0); others > kQuietLoad)
    GTEST_SKIP() << "the machine is busy: other processes kept " << cores(others) << " of " << n
                 << " cores busy during 1 s (this test needs them below " << cores(kQuietLoad) << ")";
  // A quiet machine keeps the count. Another process's burst (a test's teardown, the VM's steal
  // time) may drop it for a moment, and rightly so; a drop in each of three windows is a fault.
  int drops = 0;
  for (int window = 0; window < 3 && drops == window; ++window) {
    g_count = n;
    ASSERT_TRUE(enable_adaptive_threads(get_count, set_count));
    if (wait_for_count(n - 1, 0.5)) ++drops;
    disable_adaptive_threads();
  }
  if (drops == 3)
    if (const double others = cores_busy_with_other_processes(1.0); others > kQuietLoad)
      GTEST_SKIP() << "the machine became busy: other processes kept " << cores(others) << " of " << n
                   << " cores busy (the count rightly dropped in each of 3 windows of 0.5 s)";
  EXPECT_LT(drops, 3) << "the count dropped on a quiet machine, in each of 3 windows of 0.5 s";
  g_count = n;
  ASSERT_TRUE(enable_adaptive_threads(get_count, set_count));
  {
    BusyChild busy;
    EXPECT_TRUE(wait_for_count(n - 1, 2.0)) << "one busy core, " << n << " CPUs: count " << g_count;
    busy.stop();
    if (!wait_for_count(n, 2.0)) {
      const double others = cores_busy_with_other_processes(1.0);
      if (others > kQuietLoad) {
        disable_adaptive_threads();
        GTEST_SKIP() << "the machine became busy after the busy child ended: other processes kept " << cores(others)
                     << " of " << n << " cores busy (count " << g_count << ")";
      }
      ADD_FAILURE() << "the busy process ended: count " << g_count;
    }
  }
  disable_adaptive_threads();
}

TEST(AdaptiveThreadsUnderLoad, TheEditDropsAThreadAndLogsIt) {
  const int n = cpus_in_mask();
  if (n < 2) GTEST_SKIP() << "needs two CPUs or more in the affinity mask, has " << n;
  const auto dir = test::temp_dir("adaptive_edit");
  BusyChild busy;
  const auto r = test::run_command("env -u DRAGD3D_THREADS -u DRAGD3D_ADAPTIVE_THREADS '" +
                                   test::dragd3d_binary().string() + "' edit '" +
                                   (test::source_dir() / "examples/elephant_trunk.json").string() + "' --out '" +
                                   dir.string() + "' 2>&1");
  busy.stop();
  ASSERT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(r.out.find(" instead of " + std::to_string(n) + " (a thread on a busy core"), std::string::npos) << r.out;
  std::ifstream log(dir / "log.jsonl");
  std::string line, last;
  int fewer = 0;
  // Fewer than n, not n - 1: another process keeping a core busy as well rightly takes one more.
  while (std::getline(log, line)) {
    if (line.find("\"final\"") != std::string::npos) break;
    const size_t at = line.find("\"threads\":");
    if (at != std::string::npos && std::atoi(line.c_str() + at + 10) < n) ++fewer;
    last = line;
  }
  EXPECT_GT(fewer, 1000) << "of 2000 iterations ran with fewer than " << n << " threads; last: " << last;
}

TEST(AdaptiveThreadsUnderLoad, GeometryOnlyResultIsTheSameOnOneAndTwoThreads) {
  std::string mesh[2];
  for (int t = 1; t <= 2; ++t) {
    const auto dir = test::temp_dir("threads_" + std::to_string(t));
    const auto r = test::run_command("DRAGD3D_THREADS=" + std::to_string(t) + " '" + test::dragd3d_binary().string() +
                                     "' edit '" + (test::source_dir() / "examples/elephant_trunk.json").string() +
                                     "' --iterations 300 --no-renders --no-report --quiet --out '" + dir.string() +
                                     "' 2>&1");
    ASSERT_EQ(r.exit_code, 0) << r.out;
    std::ifstream in(dir / "elephant.off", std::ios::binary);
    mesh[t - 1].assign(std::istreambuf_iterator<char>(in), {});
    ASSERT_FALSE(mesh[t - 1].empty());
  }
  EXPECT_TRUE(mesh[0] == mesh[1]) << "the elephant edit differs between 1 and 2 threads";
}

}  // namespace
}  // namespace dragd3d
