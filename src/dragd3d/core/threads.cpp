#include "dragd3d/core/threads.h"

#include <alloca.h>
#include <fcntl.h>
#include <malloc.h>
#include <sched.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <mutex>
#include <string>
#include <thread>

#include "dragd3d/core/check.h"
#include "dragd3d/core/log.h"

namespace dragd3d {

int thread_count() {
  if (const char* env = std::getenv("DRAGD3D_THREADS"); env && *env) {
    char* end = nullptr;
    const long n = std::strtol(env, &end, 10);
    DRAGD3D_CHECK(end && *end == '\0' && n > 0 && n <= 4096,
                  "DRAGD3D_THREADS = '{}': expected a positive integer", env);
    return static_cast<int>(n);
  }
  const unsigned hw = std::thread::hardware_concurrency();
  return hw > 0 ? static_cast<int>(hw) : 1;
}

CpuTicks parse_proc_stat(std::string_view text, const std::vector<int>& cpus) {
  CpuTicks t;
  size_t pos = 0;
  while (pos < text.size()) {
    size_t end = text.find('\n', pos);
    if (end == std::string_view::npos) end = text.size();
    const std::string_view line = text.substr(pos, end - pos);
    pos = end + 1;
    if (line.size() < 4 || line.compare(0, 3, "cpu") != 0 || line[3] < '0' || line[3] > '9') continue;
    char s[256];  // on the stack: the governor leaves the heap as it found it (configure_allocator)
    const size_t n = std::min(line.size(), sizeof s - 1);
    std::memcpy(s, line.data(), n);
    s[n] = '\0';
    char* p = nullptr;
    const long cpu = std::strtol(s + 3, &p, 10);
    if (std::find(cpus.begin(), cpus.end(), cpu) == cpus.end()) continue;
    // user nice system idle iowait irq softirq steal (guest and guest_nice are inside user, nice)
    double v[8] = {};
    for (double& x : v) x = static_cast<double>(std::strtoull(p, &p, 10));
    const double idle = v[3] + v[4];
    t.busy += v[0] + v[1] + v[2] + v[5] + v[6] + v[7];
    t.total += v[0] + v[1] + v[2] + v[5] + v[6] + v[7] + idle;
  }
  return t;
}

int threads_for_free_cores(double free_cores, int ceiling) {
  return std::clamp(static_cast<int>(std::floor(free_cores + 0.4)), 1, std::max(1, ceiling));
}

namespace {

/// The measurements between two calls of adapt_threads and the count they led to.
struct Governor {
  std::mutex mutex;
  int (*get)() = nullptr;
  void (*set)(int) = nullptr;
  std::vector<int> cpus;  // the affinity mask
  int ceiling = 1;        // the count it may go up to
  int start = 1;          // the count when it was enabled
  int current = 1;        // the count it last set
  double ticks_per_second = 100;
  CpuTicks last;
  double last_own = 0;  // this process's CPU time, in ticks
  bool told = false;    // the first reduction is said at info level, later changes at debug
};

// /proc/stat is read into static storage, not the heap: even a small lasting heap allocation made
// at start-up changed the heap's layout enough to change the VAE encoder's page faults and time
// by 20-30 % (BENCHMARKS.md "OpenMP wait policy"). Its per-CPU lines come first; 256 KiB holds
// them for 2000 CPUs, and only whole lines are parsed.
char g_stat_buffer[256 * 1024];

Governor& governor() {
  static Governor g;
  return g;
}

std::atomic<bool> g_adaptive{false};
std::atomic<int64_t> g_next_sample_ns{0};
constexpr int64_t kSamplePeriodNs = 100'000'000;  // 100 ms

int64_t steady_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

/// The first `capacity` bytes of `path` at most, cut after its last whole line.
std::string_view read_lines(const char* path, char* buffer, size_t capacity) {
  const int fd = ::open(path, O_RDONLY | O_CLOEXEC);
  if (fd < 0) return {};
  size_t size = 0;
  for (ssize_t n; size < capacity && (n = ::read(fd, buffer + size, capacity - size)) > 0;) size += static_cast<size_t>(n);
  ::close(fd);
  const std::string_view text(buffer, size);
  const size_t last = text.rfind('\n');
  return size < capacity ? text : text.substr(0, last == std::string_view::npos ? 0 : last + 1);
}

double own_cpu_seconds() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

bool sample(Governor& g, CpuTicks& ticks, double& own) {
  const std::string_view text = read_lines("/proc/stat", g_stat_buffer, sizeof g_stat_buffer);
  if (text.empty()) return false;
  ticks = parse_proc_stat(text, g.cpus);
  own = own_cpu_seconds() * g.ticks_per_second;
  return ticks.total > 0;
}

}  // namespace

bool enable_adaptive_threads(int (*get)(), void (*set)(int)) {
  if (const char* env = std::getenv("DRAGD3D_ADAPTIVE_THREADS"); env && *env) {
    const std::string v = env;
    DRAGD3D_CHECK(v == "0" || v == "1", "DRAGD3D_ADAPTIVE_THREADS = '{}': expected 0 (a fixed thread count) or 1", v);
    if (v == "0") return false;
  } else if (const char* fixed = std::getenv("DRAGD3D_THREADS"); fixed && *fixed) {
    return false;  // the user fixed the count
  }
  Governor& g = governor();
  std::lock_guard lock(g.mutex);
  cpu_set_t mask;
  CPU_ZERO(&mask);
  g.cpus.clear();
  if (sched_getaffinity(0, sizeof mask, &mask) == 0)
    for (int c = 0; c < CPU_SETSIZE; ++c)
      if (CPU_ISSET(c, &mask)) g.cpus.push_back(c);
  g.get = get;
  g.set = set;
  g.start = g.current = g.ceiling = get();
  g.ticks_per_second = static_cast<double>(sysconf(_SC_CLK_TCK));
  g.told = false;
  if (g.cpus.size() < 2 || g.ceiling < 2 || !sample(g, g.last, g.last_own)) return false;  // nothing to adapt
  g_next_sample_ns.store(steady_ns() + kSamplePeriodNs, std::memory_order_relaxed);
  g_adaptive.store(true, std::memory_order_release);
  return true;
}

void disable_adaptive_threads() {
  if (!g_adaptive.exchange(false)) return;
  Governor& g = governor();
  std::lock_guard lock(g.mutex);
  if (g.current != g.start) g.set(g.start);
}

void adapt_threads() {
  if (!g_adaptive.load(std::memory_order_acquire)) return;
  const int64_t now = steady_ns();
  if (now < g_next_sample_ns.load(std::memory_order_relaxed)) return;
  Governor& g = governor();
  std::unique_lock lock(g.mutex, std::try_to_lock);
  if (!lock.owns_lock()) return;
  g_next_sample_ns.store(now + kSamplePeriodNs, std::memory_order_relaxed);
  CpuTicks ticks;
  double own = 0;
  if (!sample(g, ticks, own)) return;
  const double busy = ticks.busy - g.last.busy, total = ticks.total - g.last.total, mine = own - g.last_own;
  g.last = ticks;
  g.last_own = own;
  if (total <= 0) return;
  if (const int now_count = g.get(); now_count != g.current) g.ceiling = g.current = now_count;  // set by someone else
  const double cores = static_cast<double>(g.cpus.size());
  const double others = std::clamp((busy - mine) / total, 0.0, 1.0) * cores;  // cores busy with other processes
  const int target = threads_for_free_cores(cores - others, g.ceiling);
  if (target == g.current) return;
  g.set(target);
  const std::string what = fmt::format("other processes keep {:.1f} of {} cores busy: {} thread{} instead of {}", others,
                                       g.cpus.size(), target, target == 1 ? "" : "s", g.current);
  if (!g.told && target < g.current)
    log::info("{} (a thread on a busy core stalls the others; the prior's results depend on the count, which "
              "DRAGD3D_THREADS=N fixes)",
              what);
  else
    log::debug("{}", what);
  g.told = g.told || target < g.current;
  g.current = target;
}

void configure_allocator() {
  // Blocks up to 1 GiB come from the heap and are reused; glibc (2.36) accepts thresholds above
  // its adaptive 32 MiB maximum when they are set explicitly. The top of the heap is never
  // trimmed by free(): with a 1 GiB threshold, whether a call's freed activations left more than
  // that at the top depended on the heap's layout (a 1 KiB allocation made at start-up changed
  // it), and when they did they were returned and faulted in again on the next call: the VAE
  // encoder at 512² then took 2.4-3.5 s instead of 1.8-2.0 s (430k more page faults).
  // release_free_memory() returns the free heap when a program is done with it.
  mallopt(M_MMAP_THRESHOLD, 1 << 30);
  mallopt(M_TRIM_THRESHOLD, -1);
}

void release_free_memory() { malloc_trim(0); }

namespace detail {

void openmp_wait_policy_preinit(int /*argc*/, char** argv, char** envp) {
  // No allocation here: libc is not initialised yet.
  if (!argv || !envp) return;
  // The bounded spin is for a fixed thread count of 2 or more (adaptive threads off, as
  // enable_adaptive_threads decides it); adaptive threads keep libgomp's default spinning.
  size_t n = 0;
  const char* adaptive = nullptr;  // DRAGD3D_ADAPTIVE_THREADS's value
  const char* threads = nullptr;   // DRAGD3D_THREADS's value
  for (; envp[n]; ++n) {
    const char* e = envp[n];
    if (std::strncmp(e, "OMP_WAIT_POLICY=", 16) == 0 || std::strncmp(e, "GOMP_SPINCOUNT=", 15) == 0) return;
    if (std::strncmp(e, "DRAGD3D_ADAPTIVE_THREADS=", 25) == 0) adaptive = e + 25;
    if (std::strncmp(e, "DRAGD3D_THREADS=", 16) == 0) threads = e + 16;
  }
  const bool fixed = (adaptive && std::strcmp(adaptive, "0") == 0) ||
                     ((!adaptive || !*adaptive) && threads && *threads && std::strcmp(threads, "1") != 0);
  if (!fixed) return;
  char** env = static_cast<char**>(alloca((n + 2) * sizeof(char*)));
  for (size_t i = 0; i < n; ++i) env[i] = envp[i];
  static char spin[32] = "GOMP_SPINCOUNT=";
  std::strncat(spin, detail::kOpenmpSpinCount, sizeof spin - std::strlen(spin) - 1);
  env[n] = spin;
  env[n + 1] = nullptr;
  execve("/proc/self/exe", argv, env);
  // Only reached when the re-execution failed (no /proc): go on with libgomp's default policy.
}

}  // namespace detail

}  // namespace dragd3d
