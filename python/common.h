// What the module's two translation units share: NumPy ↔ Eigen conversions whose errors name the
// argument, the index and what was expected; the scope every call into the library runs in (the
// module's own thread count, the library's messages delivered to Python's warnings and logging);
// and the torch half's entry point.
#pragma once

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <type_traits>

namespace dragd3d::python {

namespace py = pybind11;

/// `obj` (a NumPy array, a torch tensor, nested lists) as an n×`cols` float64 matrix of finite numbers.
/// \throw InvalidInput "NAME: expected a float array of shape (n, COLS), got ..." or
/// "NAME[i, k] = nan is not finite" otherwise.
Eigen::MatrixXd real_matrix(py::handle obj, const char* name, int cols);
/// `obj` as an m×`cols` integer matrix (an integer dtype). With `bound` >= 0 every value must lie
/// in [0, bound): "F[10, 0] = 2904 is out of range (`bound_what`)", e.g. "V has 2904 vertices".
Eigen::MatrixXi index_matrix(py::handle obj, const char* name, int cols, int64_t bound = -1,
                             const std::string& bound_what = "");
/// Triangles F (m, 3) indexing the `num_vertices` rows of the positions named `positions`.
Eigen::MatrixXi face_matrix(py::handle F, Eigen::Index num_vertices, const char* positions = "V");
/// Row-major copies as NumPy arrays: float64, and int64 for indices.
py::array_t<double> to_numpy(const Eigen::MatrixXd& M);
py::array_t<int64_t> to_numpy(const Eigen::MatrixXi& M);

/// Hands the library's messages logged since the last call to Python: warnings through
/// `warnings.warn(..., dragd3d.DragD3DWarning)`, info and debug lines to the `logging` logger
/// "dragd3d". `raise` false: a warning turned into an error (-W error) is dropped (an exception
/// is already on its way). \throw py::error_already_set when a warning filter raised.
void deliver_messages(bool raise);

/// Sets the library's log level from the "dragd3d" logger's effective level (warnings always).
void sync_log_level();

/// While it lives, the calling thread's OpenMP / LibTorch thread count is the module's own
/// (DRAGD3D_THREADS, or the cores adapted to the load as the CLI does); the count the thread had
/// before is restored after, so the user's torch code never sees the module's count.
class ThreadScope {
 public:
  ThreadScope();
  ~ThreadScope();
  ThreadScope(const ThreadScope&) = delete;
  ThreadScope& operator=(const ThreadScope&) = delete;

 private:
  int saved_;
};

/// Runs `fn` (called with the GIL held; it may release it) as a call of the module: at the
/// module's thread count when `own_threads` (the dragd3d.torch ops run at the user's), with the
/// library's messages delivered to Python after it — also when it throws.
template <class Fn>
auto module_call(Fn&& fn, bool own_threads = true) -> decltype(fn()) {
  sync_log_level();
  struct Deliver {
    bool done = false;
    ~Deliver() {
      if (!done) deliver_messages(false);
    }
  } deliver;
  if constexpr (std::is_void_v<decltype(fn())>) {
    if (own_threads) {
      ThreadScope threads;
      fn();
    } else {
      fn();
    }
    deliver.done = true;
    deliver_messages(true);
  } else {
    auto result = [&] {
      if (!own_threads) return fn();
      ThreadScope threads;
      return fn();
    }();
    deliver.done = true;
    deliver_messages(true);
    return result;
  }
}

/// Registers dragd3d.torch's native half (PoissonSolver, operators, render) in `m` (torch_bindings.cpp).
void bind_torch(py::module_& m);

}  // namespace dragd3d::python
