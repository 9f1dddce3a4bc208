#include "dragd3d/core/threads.h"

#include <alloca.h>
#include <malloc.h>
#include <unistd.h>

#include <cstdlib>
#include <cstring>
#include <string>
#include <thread>

#include "dragd3d/core/check.h"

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

void configure_allocator() {
  // Blocks up to 1 GiB come from the heap and are reused; glibc (2.36) accepts thresholds above
  // its adaptive 32 MiB maximum when they are set explicitly. Up to 1 GiB of free heap is kept.
  mallopt(M_MMAP_THRESHOLD, 1 << 30);
  mallopt(M_TRIM_THRESHOLD, 1 << 30);
}

namespace detail {

void openmp_wait_policy_preinit(int /*argc*/, char** argv, char** envp) {
  // No allocation here: libc is not initialised yet.
  if (!argv || !envp) return;
  size_t n = 0;
  for (; envp[n]; ++n)
    if (std::strncmp(envp[n], "OMP_WAIT_POLICY=", 16) == 0 || std::strncmp(envp[n], "GOMP_SPINCOUNT=", 15) == 0) return;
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
