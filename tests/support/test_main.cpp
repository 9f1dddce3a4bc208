// GoogleTest main for every test executable: LibTorch uses the machine's threads (or
// DRAGD3D_THREADS), as the CLI does.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include "dragd3d/core/threads.h"

int main(int argc, char** argv) {
  dragd3d::configure_allocator();
  ::testing::InitGoogleTest(&argc, argv);
  torch::set_num_threads(dragd3d::thread_count());
  return RUN_ALL_TESTS();
}
