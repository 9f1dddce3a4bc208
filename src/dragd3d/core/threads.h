// How many CPU threads dragd3d uses (the hardware's count, or DRAGD3D_THREADS when set), how
// they wait (OpenMP's wait policy), and the allocator settings of the executables.
#pragma once

namespace dragd3d {

/// Thread count from `DRAGD3D_THREADS` (a positive integer) or else the hardware concurrency.
/// \throw InvalidInput when DRAGD3D_THREADS is set but not a positive integer.
int thread_count();

}  // namespace dragd3d

namespace dragd3d {

/// Keeps freed large blocks in the process instead of returning each to the OS: glibc maps
/// every allocation above 128 KiB (adaptively up to 32 MiB) with mmap, and the page faults of
/// re-mapping per-iteration tensors were measured to cost more than rendering itself here, and
/// two thirds of the SD VAE encoder's forward + backward at 512² (its activations are 134 MB).
/// Blocks up to 1 GiB are then reused from the heap, and up to 1 GiB of free heap is kept.
/// Call once at the start of main.
void configure_allocator();

}  // namespace dragd3d

namespace dragd3d::detail {

/// The .preinit_array entry of DRAGD3D_OPENMP_BOUNDED_SPIN(): when neither OMP_WAIT_POLICY nor
/// GOMP_SPINCOUNT is set, re-executes the program (/proc/self/exe, same arguments) with
/// GOMP_SPINCOUNT=<kOpenmpSpinCount> added to its environment; otherwise (the user's choice, or the
/// re-executed process) returns. Runs before any library is initialised, so nothing but the
/// dynamic loader's work is done twice.
void openmp_wait_policy_preinit(int argc, char** argv, char** envp);

/// The spin count the executables give libgomp's threads: long enough that a quiet machine keeps
/// its speed (passive waiting, 0, cost 22-40 % there), short enough that a busy core does not
/// stall every parallel region (libgomp's default, 300000, made them 2-4x slower). Measured:
/// BENCHMARKS.md, "OpenMP wait policy".
inline constexpr const char* kOpenmpSpinCount = "1000";

}  // namespace dragd3d::detail

/// Makes an executable's OpenMP threads (LibTorch's and dragd3d's at::parallel_for, one libgomp
/// pool) spin a bounded 1000 iterations before they block, instead of ~300k after each parallel
/// region: with a spinning pool, a second busy process on a shared core made the chair DDS edit
/// 12–18× slower (BENCHMARKS.md, "OpenMP wait policy"). libgomp reads the policy from the
/// environment while it is being loaded, before main() or any constructor runs, so setenv() in
/// main is too late; the only earlier hook is the executable's .preinit_array, and an environment
/// changed there is reset by libc's own initialisation, hence the re-execution. A user's
/// OMP_WAIT_POLICY or GOMP_SPINCOUNT is kept as it is. Use once, at namespace scope, in the file
/// holding main() of an executable (not in a shared library: .preinit_array is an executable's).
#define DRAGD3D_OPENMP_BOUNDED_SPIN()                                                             \
  __attribute__((used, section(".preinit_array"))) static void (*const dragd3d_openmp_wait_entry)( \
      int, char**, char**) = &::dragd3d::detail::openmp_wait_policy_preinit
