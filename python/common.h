// What the module's two translation units share: NumPy ↔ Eigen conversions whose errors name the
// argument and the expected shape, and the torch half's entry point.
#pragma once

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <Eigen/Core>

namespace dragd3d::python {

namespace py = pybind11;

/// `obj` (a NumPy array, a torch tensor, nested lists) as an n×`cols` float64 matrix.
/// \throw InvalidInput "NAME: expected a float array of shape (n, COLS), got ..." otherwise.
Eigen::MatrixXd real_matrix(py::handle obj, const char* name, int cols);
/// `obj` as an m×`cols` integer matrix (an integer dtype, each value fitting 32 bits).
Eigen::MatrixXi index_matrix(py::handle obj, const char* name, int cols);
/// Row-major copies as NumPy arrays: float64, and int64 for indices.
py::array_t<double> to_numpy(const Eigen::MatrixXd& M);
py::array_t<int64_t> to_numpy(const Eigen::MatrixXi& M);

/// Registers dragd3d.torch's native half (PoissonSolver, render) in `m` (torch_bindings.cpp).
void bind_torch(py::module_& m);

}  // namespace dragd3d::python
