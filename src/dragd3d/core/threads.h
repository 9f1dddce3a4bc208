// How many CPU threads dragd3d uses (the hardware's count, or DRAGD3D_THREADS when set), how
// many of them while other processes keep cores busy (adaptive threads), how they wait (OpenMP's
// wait policy), and the allocator settings of the executables.
#pragma once

#include <string_view>
#include <vector>

namespace dragd3d {

/// Thread count from `DRAGD3D_THREADS` (a positive integer) or else the hardware concurrency.
/// \throw InvalidInput when DRAGD3D_THREADS is set but not a positive integer.
int thread_count();

}  // namespace dragd3d

namespace dragd3d {

/// Busy and total time of a set of CPUs, in clock ticks (sysconf(_SC_CLK_TCK)).
struct CpuTicks {
  double busy = 0;   ///< user + nice + system + irq + softirq + steal
  double total = 0;  ///< busy + idle + iowait
};

/// Sums the "cpuN ..." lines of /proc/stat's text over the CPUs listed in `cpus` (lines of other
/// CPUs, the aggregate "cpu" line and the rest are skipped). guest time is already in user.
CpuTicks parse_proc_stat(std::string_view text, const std::vector<int>& cpus);

/// The thread count for `free_cores` cores left free by other processes, out of `ceiling`: the
/// cores a thread can have to itself (a core counts from 0.6 free), at least 1.
int threads_for_free_cores(double free_cores, int ceiling);

/// Adaptive threads: OpenMP's threads wait for each other at the end of every parallel region,
/// so one of them on a core that another process keeps busy stalls the whole team (a compiler on
/// the second of two cores made the chair DDS edit 12-18x slower). Once enabled, adapt_threads()
/// measures, every 100 ms at most, how much of this process's CPUs (its affinity mask) other
/// processes used since the last measurement (/proc/stat minus this process's own CPU time) and
/// sets the thread count to the cores left free (threads_for_free_cores), up to the count set
/// when it was enabled or set since by someone else; it gives the threads back when the other
/// work stops. `get` and `set` read and set the thread count (at::get_num_threads,
/// at::set_num_threads; core does not link LibTorch). The count stays fixed when the user fixed it
/// (DRAGD3D_THREADS set, unless DRAGD3D_ADAPTIVE_THREADS=1) or with DRAGD3D_ADAPTIVE_THREADS=0:
/// a result that depends on the thread count (the prior's reductions do) then does not depend on
/// the machine's load. Returns whether it is enabled.
/// \throw InvalidInput when DRAGD3D_ADAPTIVE_THREADS is set to other than 0 or 1.
bool enable_adaptive_threads(int (*get)(), void (*set)(int));

/// Turns adaptive threads off again and restores the count it started from (tests).
void disable_adaptive_threads();

/// One cheap check (a clock read) per call; the measurement and any change of the thread count
/// happen at most every 100 ms. Call once per iteration of a long loop, from the thread that
/// runs the loop's parallel regions. Does nothing unless enabled.
void adapt_threads();

}  // namespace dragd3d

namespace dragd3d {

/// Keeps freed large blocks in the process instead of returning each to the OS: glibc maps
/// every allocation above 128 KiB (adaptively up to 32 MiB) with mmap, and the page faults of
/// re-mapping per-iteration tensors were measured to cost more than rendering itself here, and
/// two thirds of the SD VAE encoder's forward + backward at 512² (its activations are 134 MB).
/// Blocks up to 1 GiB are then reused from the heap, and the free heap is kept (free() never
/// trims it: a call's freed activations would otherwise be returned and faulted in again by the
/// next call whenever they happened to lie at the top). Call once at the start of main.
void configure_allocator();

/// Returns the free heap to the OS (malloc_trim): for long-running programs between pieces of work
/// (the server after each job), since configure_allocator() keeps it.
void release_free_memory();

}  // namespace dragd3d

namespace dragd3d::detail {

/// The .preinit_array entry of DRAGD3D_OPENMP_BOUNDED_SPIN(): when the thread count is fixed
/// (adaptive threads off: DRAGD3D_ADAPTIVE_THREADS=0, or DRAGD3D_THREADS set to 2 or more
/// without DRAGD3D_ADAPTIVE_THREADS=1) and neither OMP_WAIT_POLICY nor GOMP_SPINCOUNT is set,
/// re-executes the program (/proc/self/exe, same arguments) with GOMP_SPINCOUNT=<kOpenmpSpinCount>
/// added to its environment; otherwise (adaptive threads, the user's choice, or the re-executed
/// process) returns. Runs before any library is initialised, so nothing but the dynamic loader's
/// work is done twice.
void openmp_wait_policy_preinit(int argc, char** argv, char** envp);

/// The spin count the executables give libgomp's threads at a fixed thread count: long enough that a quiet machine keeps
/// its speed (passive waiting, 0, cost 22-40 % there), short enough that a busy core does not
/// stall every parallel region (libgomp's default, 300000, made them 2-4x slower). Measured:
/// BENCHMARKS.md, "OpenMP wait policy".
inline constexpr const char* kOpenmpSpinCount = "1000";

}  // namespace dragd3d::detail

/// Makes an executable's OpenMP threads (LibTorch's and dragd3d's at::parallel_for, one libgomp
/// pool) spin a bounded 1000 iterations before they block, instead of ~300k after each parallel
/// region, when the thread count is fixed: with a spinning pool, a second busy process on a shared
/// core made the chair DDS edit 12–18× slower (BENCHMARKS.md, "OpenMP wait policy"). With the
/// default, adaptive threads (enable_adaptive_threads), the pool keeps libgomp's spinning, which a
/// quiet machine runs fastest, and gives up the busy cores instead. libgomp reads the policy from
/// the environment while it is being loaded, before main() or any constructor runs, so setenv() in
/// main is too late; the only earlier hook is the executable's .preinit_array, and an environment
/// changed there is reset by libc's own initialisation, hence the re-execution. A user's
/// OMP_WAIT_POLICY or GOMP_SPINCOUNT is kept as it is. Use once, at namespace scope, in the file
/// holding main() of an executable (not in a shared library: .preinit_array is an executable's).
#define DRAGD3D_OPENMP_BOUNDED_SPIN()                                                             \
  __attribute__((used, section(".preinit_array"))) static void (*const dragd3d_openmp_wait_entry)( \
      int, char**, char**) = &::dragd3d::detail::openmp_wait_policy_preinit
