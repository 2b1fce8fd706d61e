// rpdhmm._core: the compiled kernels. Private; the public API is the Python
// package around it (rpdhmm/__init__.py).
#include "bindings.hpp"

PYBIND11_MODULE(_core, m) {
  m.doc() = "rpdhmm compiled kernels (private: use the rpdhmm package).";
  m.attr("__version__") = rpdhmm::version();
#ifdef RPDHMM_HAS_CHOLMOD
  m.attr("has_cholmod") = true;
#else
  m.attr("has_cholmod") = false;
#endif
  rpdhmm::python::bind_delta(m);
  rpdhmm::python::bind_generator(m);
  rpdhmm::python::bind_hmm(m);
  rpdhmm::python::bind_frames(m);
}
