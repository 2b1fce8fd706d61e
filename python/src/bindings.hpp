// Shared helpers for the pybind11 bindings of rpdhmm._core.
#pragma once

#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <string>

#include "rpdhmm/check.hpp"
#include "rpdhmm/fwd.hpp"

namespace rpdhmm {
namespace python {

namespace py = pybind11;

/// A C-ordered float64 array (converted from any numeric array if needed).
using DoubleArray = py::array_t<double, py::array::c_style | py::array::forcecast>;

/// Shape of a NumPy array as text, "(2, 6, 6)".
inline std::string shape_of(const py::array& a) {
  std::string s = "(";
  for (py::ssize_t i = 0; i < a.ndim(); ++i) {
    if (i) s += ", ";
    s += std::to_string(a.shape(i));
  }
  if (a.ndim() == 1) s += ",";
  return s + ")";
}

/// View a (K, d, d) array as the (K*d) x d block column the kernels take.
/// Checks the number of dimensions and that the blocks are square; `d` < 0
/// accepts any block size.
inline Eigen::Map<const RowMatrixXd> block_stack(const DoubleArray& a, const char* function,
                                                 const char* argument, Index d = -1) {
  RPDHMM_CHECK_ARG(a.ndim() == 3 && a.shape(1) == a.shape(2) && (d < 0 || a.shape(1) == d),
                   function, argument,
                   "a (K, d, d) array of square blocks"
                       << (d >= 0 ? " with d = " + std::to_string(d) : std::string()),
                   "shape " << shape_of(a));
  return Eigen::Map<const RowMatrixXd>(a.data(), a.shape(0) * a.shape(1), a.shape(2));
}

/// A (K*d) x d block column returned to Python as a (K, d, d) array.
inline py::array_t<double> to_block_array(const RowMatrixXd& stack, Index d) {
  const Index K = d > 0 ? stack.rows() / d : 0;
  py::array_t<double> out({K, d, d});
  std::copy(stack.data(), stack.data() + stack.size(), out.mutable_data());
  return out;
}

void bind_delta(py::module_& m);
void bind_generator(py::module_& m);
void bind_hmm(py::module_& m);
void bind_frames(py::module_& m);

}  // namespace python
}  // namespace rpdhmm
