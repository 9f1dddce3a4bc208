// DRAGD3D_THREADS overrides the hardware thread count; a bad value is a clear error.
#include "dragd3d/core/threads.h"

#include <gtest/gtest.h>

#include <cstdlib>
#include <thread>

#include "dragd3d/core/error.h"

namespace dragd3d {
namespace {

struct EnvGuard {
  std::string saved;
  bool had = false;
  EnvGuard() {
    if (const char* v = std::getenv("DRAGD3D_THREADS")) had = true, saved = v;
  }
  ~EnvGuard() { had ? setenv("DRAGD3D_THREADS", saved.c_str(), 1) : unsetenv("DRAGD3D_THREADS"); }
};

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

}  // namespace
}  // namespace dragd3d
