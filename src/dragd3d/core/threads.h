// How many CPU threads dragd3d uses: the hardware's count, or DRAGD3D_THREADS when set.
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
