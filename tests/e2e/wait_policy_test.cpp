// The dragd3d executable sets its own OpenMP wait policy (core/threads.h,
// DRAGD3D_OPENMP_BOUNDED_SPIN): libgomp, as it reports itself with OMP_DISPLAY_ENV=verbose, spins
// 1000 iterations (kOpenmpSpinCount) before it blocks when the user set nothing, and keeps a user's OMP_WAIT_POLICY or
// GOMP_SPINCOUNT; the arguments reach the program unchanged through the re-execution.
#include <gtest/gtest.h>

#include <string>

#include "support/fixtures.h"

namespace dragd3d {
namespace {

std::string run(const std::string& env, const std::string& args) {
  const auto r = test::run_command("env -u OMP_WAIT_POLICY -u GOMP_SPINCOUNT OMP_DISPLAY_ENV=verbose " + env + " '" +
                                   test::dragd3d_binary().string() + "' " + args + " 2>&1");
  EXPECT_EQ(r.exit_code, 0) << r.out;
  return r.out;
}

TEST(WaitPolicy, BoundedSpinUnlessTheUserChose) {
  std::string out = run("", "--version");
  EXPECT_NE(out.find("GOMP_SPINCOUNT = '1000'"), std::string::npos) << out;
  EXPECT_NE(out.find("dragd3d "), std::string::npos) << out;  // --version reached main
  // The policy is reported once: one process image initialised libgomp with it.
  EXPECT_EQ(out.find("GOMP_SPINCOUNT", out.find("GOMP_SPINCOUNT") + 1), std::string::npos) << out;

  out = run("GOMP_SPINCOUNT=12345", "--version");
  EXPECT_NE(out.find("GOMP_SPINCOUNT = '12345'"), std::string::npos) << out;
  out = run("OMP_WAIT_POLICY=active", "--version");
  EXPECT_NE(out.find("OMP_WAIT_POLICY = 'ACTIVE'"), std::string::npos) << out;
  EXPECT_EQ(out.find("GOMP_SPINCOUNT = '1000'"), std::string::npos) << out;
}

TEST(WaitPolicy, ArgumentsSurviveTheReexecution) {
  // Quoted arguments with spaces reach the subcommand as they were: info names the missing file.
  const auto r = test::run_command("env -u OMP_WAIT_POLICY -u GOMP_SPINCOUNT '" + test::dragd3d_binary().string() +
                                   "' info '/nonexistent dir/a b.obj' 2>&1");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.out.find("/nonexistent dir/a b.obj"), std::string::npos) << r.out;
}

}  // namespace
}  // namespace dragd3d
