// DRAGD3D_THREADS overrides the hardware thread count; a bad value is a clear error. Adaptive
// threads: /proc/stat's per-CPU lines are summed over the affinity mask, a core counts as free
// from 0.6, and the count stays fixed where the user fixed it. (Under a real competing process:
// tests/load.) The allocator keeps the free heap until release_free_memory().
#include "dragd3d/core/threads.h"

#include <gtest/gtest.h>
#include <malloc.h>
#include <sched.h>

#include <cstdlib>
#include <thread>

#include "dragd3d/core/error.h"

namespace dragd3d {
namespace {

struct EnvGuard {
  std::string name, saved;
  bool had = false;
  explicit EnvGuard(std::string n = "DRAGD3D_THREADS") : name(std::move(n)) {
    if (const char* v = std::getenv(name.c_str())) had = true, saved = v;
  }
  ~EnvGuard() { had ? setenv(name.c_str(), saved.c_str(), 1) : unsetenv(name.c_str()); }
};

// Two 700 MB blocks (below the 1 GiB mmap threshold: from the heap) freed together leave 1.4 GB
// free at the top of the heap: kept (before, over the 1 GiB trim threshold, returned and faulted in
// again by the next call that needed it), then returned by release_free_memory(). Untouched
// memory: no page is faulted in.
TEST(Allocator, KeepsTheFreeHeapUntilReleased) {
#if defined(__SANITIZE_ADDRESS__)
  GTEST_SKIP() << "AddressSanitizer replaces glibc's malloc: its heap is not the one configured";
#endif
  configure_allocator();  // as test_main does; again here so the test states what it relies on
  const size_t block = size_t{700} << 20;
  const size_t before = mallinfo2().arena;
  void* a = std::malloc(block);
  void* b = std::malloc(block);
  ASSERT_TRUE(a && b);
  ASSERT_GE(mallinfo2().arena, before + 2 * block) << "the blocks were not taken from the heap";
  std::free(b);
  std::free(a);
  EXPECT_GE(mallinfo2().arena, before + 2 * block) << "free() trimmed the heap";
  release_free_memory();
  EXPECT_LT(mallinfo2().arena, before + block);
}

TEST(Threads, DefaultIsHardwareConcurrency) {
  EnvGuard g;
  unsetenv("DRAGD3D_THREADS");
  EXPECT_EQ(thread_count(), static_cast<int>(std::max(1u, std::thread::hardware_concurrency())));
}

TEST(Threads, EnvironmentOverrides) {
  EnvGuard g;
  setenv("DRAGD3D_THREADS", "3", 1);
  EXPECT_EQ(thread_count(), 3);
  for (const char* bad : {"0", "-2", "two", "4x"}) {
    setenv("DRAGD3D_THREADS", bad, 1);
    EXPECT_THROW(thread_count(), InvalidInput) << bad;
  }
}

TEST(AdaptiveThreads, ProcStatSumsTheMaskedCpus) {
  const std::string text =
      "cpu  900 9 90 9000 90 9 9 9 0 0\n"
      "cpu0 100 1 10 1000 10 1 1 1 0 0\n"
      "cpu1 200 2 20 2000 20 2 2 2 5 0\n"
      "cpu12 300 3 30 3000 30 3 3 3 0 0\n"
      "intr 12345 1 2 3\n"
      "ctxt 999\n";
  // busy = user + nice + system + irq + softirq + steal; total adds idle + iowait.
  CpuTicks t = parse_proc_stat(text, {1, 12});
  EXPECT_DOUBLE_EQ(t.busy, (200 + 2 + 20 + 2 + 2 + 2) + (300 + 3 + 30 + 3 + 3 + 3));
  EXPECT_DOUBLE_EQ(t.total, t.busy + 2000 + 20 + 3000 + 30);
  t = parse_proc_stat(text, {0});
  EXPECT_DOUBLE_EQ(t.busy, 114);
  EXPECT_DOUBLE_EQ(t.total, 1124);
  t = parse_proc_stat(text, {5});  // not in the file; the aggregate "cpu" line is never taken
  EXPECT_EQ(t.total, 0);
}

TEST(AdaptiveThreads, ThreadsForFreeCores) {
  EXPECT_EQ(threads_for_free_cores(2.0, 2), 2);
  EXPECT_EQ(threads_for_free_cores(1.7, 2), 2);   // 0.6 of a core counts
  EXPECT_EQ(threads_for_free_cores(1.5, 2), 1);
  EXPECT_EQ(threads_for_free_cores(1.33, 2), 1);  // 2 spinning threads + 1 busy process on 2 cores
  EXPECT_EQ(threads_for_free_cores(0.0, 2), 1);   // never below one
  EXPECT_EQ(threads_for_free_cores(15.1, 16), 15);
  EXPECT_EQ(threads_for_free_cores(16.0, 8), 8);  // never above the ceiling
}

int g_count = 4;
int get_count() { return g_count; }
void set_count(int n) { g_count = n; }

TEST(AdaptiveThreads, FixedWhereTheUserFixedIt) {
  EnvGuard threads, adaptive("DRAGD3D_ADAPTIVE_THREADS");
  unsetenv("DRAGD3D_ADAPTIVE_THREADS");
  setenv("DRAGD3D_THREADS", "4", 1);
  EXPECT_FALSE(enable_adaptive_threads(get_count, set_count));
  unsetenv("DRAGD3D_THREADS");
  setenv("DRAGD3D_ADAPTIVE_THREADS", "0", 1);
  EXPECT_FALSE(enable_adaptive_threads(get_count, set_count));
  setenv("DRAGD3D_ADAPTIVE_THREADS", "yes", 1);
  try {
    enable_adaptive_threads(get_count, set_count);
    ADD_FAILURE() << "expected InvalidInput";
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("DRAGD3D_ADAPTIVE_THREADS = 'yes'"), std::string::npos) << e.what();
  }
  // DRAGD3D_ADAPTIVE_THREADS=1 adapts a count the user set, on a machine with two CPUs or more.
  setenv("DRAGD3D_THREADS", "4", 1);
  setenv("DRAGD3D_ADAPTIVE_THREADS", "1", 1);
  g_count = 4;
  cpu_set_t mask;
  CPU_ZERO(&mask);
  ASSERT_EQ(sched_getaffinity(0, sizeof mask, &mask), 0);
  EXPECT_EQ(enable_adaptive_threads(get_count, set_count), CPU_COUNT(&mask) >= 2);
  disable_adaptive_threads();
  EXPECT_EQ(g_count, 4);
  g_count = 1;  // one thread: nothing to adapt
  EXPECT_FALSE(enable_adaptive_threads(get_count, set_count));
}

}  // namespace
}  // namespace dragd3d
