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
  m.def(
      "build_info",
      [] {
        pybind11::dict info;
        info["version"] = rpdhmm::version();
#ifdef RPDHMM_NATIVE_BUILD
        info["native"] = true;
#else
        info["native"] = false;
#endif
        info["simd"] = Eigen::SimdInstructionSetsInUse();
#ifdef __FMA__
        info["fma"] = true;
#else
        info["fma"] = false;
#endif
        info["eigen"] = std::to_string(EIGEN_WORLD_VERSION) + "." +
                        std::to_string(EIGEN_MAJOR_VERSION) + "." +
                        std::to_string(EIGEN_MINOR_VERSION);
#ifdef RPDHMM_HAS_CHOLMOD
        info["cholmod"] = true;
#else
        info["cholmod"] = false;
#endif
        return info;
      },
      "How the compiled kernels were built: version, native (compiled for the build "
      "machine's CPU), simd (Eigen's instruction sets), fma, eigen (its version), cholmod.");
  rpdhmm::python::bind_delta(m);
  rpdhmm::python::bind_generator(m);
  rpdhmm::python::bind_hmm(m);
  rpdhmm::python::bind_frames(m);
}
