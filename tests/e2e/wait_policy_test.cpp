// The dragd3d executable sets its own OpenMP wait policy (core/threads.h,
// DRAGD3D_OPENMP_BOUNDED_SPIN): at a fixed thread count (DRAGD3D_THREADS=2,
// DRAGD3D_ADAPTIVE_THREADS=0) libgomp, as it reports itself with OMP_DISPLAY_ENV=verbose, spins
// 1000 iterations (kOpenmpSpinCount) before it blocks; with adaptive threads (the default) and
// one thread it keeps libgomp's default; a user's OMP_WAIT_POLICY or GOMP_SPINCOUNT is kept; the
// arguments reach the program unchanged through the re-execution.
#include <gtest/gtest.h>

#include <string>

#include "support/fixtures.h"

namespace dragd3d {
namespace {

std::string run(const std::string& env, const std::string& args) {
  const auto r = test::run_command(
      "env -u OMP_WAIT_POLICY -u GOMP_SPINCOUNT -u DRAGD3D_THREADS -u DRAGD3D_ADAPTIVE_THREADS OMP_DISPLAY_ENV=verbose " +
      env + " '" + test::dragd3d_binary().string() + "' " + args + " 2>&1");
  EXPECT_EQ(r.exit_code, 0) << r.out;
  return r.out;
}

bool bounded(const std::string& out) { return out.find("GOMP_SPINCOUNT = '1000'") != std::string::npos; }

TEST(WaitPolicy, BoundedSpinAtAFixedCountUnlessTheUserChose) {
  std::string out = run("DRAGD3D_THREADS=2", "--version");
  EXPECT_TRUE(bounded(out)) << out;
  EXPECT_NE(out.find("dragd3d "), std::string::npos) << out;  // --version reached main
  // The policy is reported once: one process image initialised libgomp with it.
  EXPECT_EQ(out.find("GOMP_SPINCOUNT", out.find("GOMP_SPINCOUNT") + 1), std::string::npos) << out;
  EXPECT_TRUE(bounded(run("DRAGD3D_ADAPTIVE_THREADS=0", "--version")));

  // Adaptive threads (the default, or asked for) and a single thread keep libgomp's spinning.
  for (const char* env : {"", "DRAGD3D_THREADS=2 DRAGD3D_ADAPTIVE_THREADS=1", "DRAGD3D_THREADS=1"}) {
    out = run(env, "--version");
    EXPECT_FALSE(bounded(out)) << env << "\n" << out;
    EXPECT_NE(out.find("GOMP_SPINCOUNT"), std::string::npos) << env << "\n" << out;
  }

  out = run("DRAGD3D_THREADS=2 GOMP_SPINCOUNT=12345", "--version");
  EXPECT_NE(out.find("GOMP_SPINCOUNT = '12345'"), std::string::npos) << out;
  out = run("DRAGD3D_THREADS=2 OMP_WAIT_POLICY=active", "--version");
  EXPECT_NE(out.find("OMP_WAIT_POLICY = 'ACTIVE'"), std::string::npos) << out;
  EXPECT_FALSE(bounded(out)) << out;
}

TEST(WaitPolicy, ArgumentsSurviveTheReexecution) {
  // Quoted arguments with spaces reach the subcommand as they were: info names the missing file.
  const auto r = test::run_command("env -u OMP_WAIT_POLICY -u GOMP_SPINCOUNT -u DRAGD3D_ADAPTIVE_THREADS "
                                   "DRAGD3D_THREADS=2 '" + test::dragd3d_binary().string() +
                                   "' info '/nonexistent dir/a b.obj' 2>&1");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.out.find("/nonexistent dir/a b.obj"), std::string::npos) << r.out;
}

}  // namespace
}  // namespace dragd3d
