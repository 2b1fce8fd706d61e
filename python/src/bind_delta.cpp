// Bindings for rpdhmm/delta.hpp.
#include "rpdhmm/delta.hpp"

#include "bindings.hpp"

namespace rpdhmm {
namespace python {

void bind_delta(py::module_& m) {
  py::class_<DeltaWindows>(m, "DeltaWindows",
                           "An ordered list of odd-length delta windows (paper eq. 4-6).")
      .def(py::init<std::vector<std::vector<double>>>(), py::arg("windows"),
           "Windows as lists of coefficients from tau = -L(k) to L(k); each of odd length.")
      .def_static("standard", &DeltaWindows::standard,
                  "The paper's windows (1), (-1/2, 0, 1/2), (1/4, -1/2, 1/4) (eq. 5-6).")
      .def_property_readonly("count", &DeltaWindows::count, "Number of windows K.")
      .def_property_readonly("max_half_width", &DeltaWindows::max_half_width,
                             "L' = max_k L(k) (eq. 21).")
      .def_property_readonly(
          "windows",
          [](const DeltaWindows& w) {
            std::vector<std::vector<double>> out;
            for (Index k = 0; k < w.count(); ++k) out.push_back(w.window(k));
            return out;
          },
          "The windows' coefficients.")
      .def("half_width", &DeltaWindows::half_width, py::arg("k"), "L(k) of window k.")
      .def("num_feature_frames", &DeltaWindows::num_feature_frames, py::arg("T"),
           "F = T - 2L': frames where every window fits.")
      .def("features", &DeltaWindows::features, py::arg("x"),
           "Features xi = W x of a (T, m) trajectory: (T - 2L', K*m), row i is frame L' + i.")
      .def("transpose_apply", &DeltaWindows::transpose_apply, py::arg("g"),
           "W^T g for a (T - 2L', K*m) array; returns (T, m).")
      .def("__repr__",
           [](const DeltaWindows& w) {
             std::string s = "DeltaWindows([";
             for (Index k = 0; k < w.count(); ++k) {
               if (k) s += ", ";
               s += "[";
               for (size_t i = 0; i < w.window(k).size(); ++i) {
                 if (i) s += ", ";
                 s += py::repr(py::float_(w.window(k)[i])).cast<std::string>();
               }
               s += "]";
             }
             return s + "])";
           })
      .def(py::pickle(
          [](const DeltaWindows& w) {
            std::vector<std::vector<double>> out;
            for (Index k = 0; k < w.count(); ++k) out.push_back(w.window(k));
            return py::make_tuple(out);
          },
          [](py::tuple t) { return DeltaWindows(t[0].cast<std::vector<std::vector<double>>>()); }));
}

}  // namespace python
}  // namespace rpdhmm
