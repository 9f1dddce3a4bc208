#include "dragd3d/geometry/parallel.h"

#include <ATen/Parallel.h>
#include <gtest/gtest.h>

namespace dragd3d {
namespace {

// Fails in a build where the library's translation units lack -fopenmp (every at::parallel_for
// then runs inline on the calling thread), whatever the machine's core count.
TEST(Parallel, LibraryLoopsRunOnAsManyThreadsAsLibTorchIsSetTo) {
  const int before = at::get_num_threads();
  for (int threads : {1, 2, 3}) {
    at::set_num_threads(threads);
    EXPECT_EQ(parallel_for_threads(), threads) << "at::set_num_threads(" << threads << ")";
  }
  at::set_num_threads(before);
}

}  // namespace
}  // namespace dragd3d
