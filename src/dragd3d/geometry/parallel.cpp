#include "dragd3d/geometry/parallel.h"

#include <ATen/Parallel.h>

#include <algorithm>
#include <thread>
#include <vector>

#include "dragd3d/core/threads.h"

namespace dragd3d {

int parallel_for_threads() {
  const int n = at::get_num_threads();
  std::vector<std::thread::id> ids(static_cast<size_t>(n));
  at::parallel_for(0, n, 1, [&](int64_t begin, int64_t end) {
    for (int64_t i = begin; i < end; ++i) ids[static_cast<size_t>(i)] = std::this_thread::get_id();
  });
  std::sort(ids.begin(), ids.end());
  return static_cast<int>(std::unique(ids.begin(), ids.end()) - ids.begin());
}

int configure_threads() {
  at::set_num_threads(thread_count());
  enable_adaptive_threads([] { return at::get_num_threads(); }, [](int n) { at::set_num_threads(n); });
  return at::get_num_threads();
}

}  // namespace dragd3d
