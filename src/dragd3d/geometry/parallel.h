// Whether this library's parallel loops really run in parallel. at::parallel_for is a header
// template: with LibTorch's OpenMP backend its `#pragma omp parallel` is compiled in the calling
// translation unit, so a build without -fopenmp runs every loop on one thread without a word.
// geometry is the lowest module that uses LibTorch; every module above it compiles with the
// same flags (the dragd3d_torch target), so one probe here speaks for all of them.
#pragma once

namespace dragd3d {

/// How many distinct threads one at::parallel_for over at::get_num_threads() items ran on:
/// at::get_num_threads() in a correct build, 1 in one compiled without OpenMP.
int parallel_for_threads();

/// What the executables do before their first parallel region: LibTorch's thread count from
/// thread_count() (DRAGD3D_THREADS or the hardware's), and adaptive threads on LibTorch's count
/// (core/threads.h) unless the count was fixed (DRAGD3D_THREADS set, DRAGD3D_ADAPTIVE_THREADS=0).
/// Returns the thread count.
int configure_threads();

}  // namespace dragd3d
