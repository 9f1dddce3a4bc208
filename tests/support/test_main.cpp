// GoogleTest main for every test executable: LibTorch uses the machine's threads (or
// DRAGD3D_THREADS), as the CLI does, and the count is fixed for the commands the tests run too
// (DRAGD3D_THREADS is set when CTest has not set it), so that no result of theirs depends on the
// machine's load through adaptive threads; tests/load unsets it where it tests them. The folders
// the tests made under the temp folder are removed after a run in which every test passed; a
// failed run (or DRAGD3D_KEEP_TEST_DIRS) keeps them.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>

#include "dragd3d/core/threads.h"
#include "support/fixtures.h"

int main(int argc, char** argv) {
  dragd3d::configure_allocator();
  ::testing::InitGoogleTest(&argc, argv);
  const int threads = dragd3d::thread_count();
  ::setenv("DRAGD3D_THREADS", std::to_string(threads).c_str(), 0);
  torch::set_num_threads(threads);
  const int rc = RUN_ALL_TESTS();
  if (rc == 0 && std::getenv("DRAGD3D_KEEP_TEST_DIRS") == nullptr) {
    dragd3d::test::remove_temp_dirs();
  } else if (rc != 0) {
    std::fprintf(stderr, "test folders kept for inspection: %s/dragd3d-test-*-%d\n",
                 std::filesystem::temp_directory_path().c_str(), static_cast<int>(::getpid()));
  }
  return rc;
}
