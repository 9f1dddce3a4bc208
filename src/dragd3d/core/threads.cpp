#include "dragd3d/core/threads.h"

#include <malloc.h>

#include <cstdlib>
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

}  // namespace dragd3d
