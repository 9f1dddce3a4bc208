// How many CPU threads dragd3d uses: the hardware's count, or DRAGD3D_THREADS when set.
#pragma once

namespace dragd3d {

/// Thread count from `DRAGD3D_THREADS` (a positive integer) or else the hardware concurrency.
/// \throw InvalidInput when DRAGD3D_THREADS is set but not a positive integer.
int thread_count();

}  // namespace dragd3d
