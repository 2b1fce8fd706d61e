// Bindings for rpdhmm/hmm.hpp. The model crosses as one HmmParams object
// (means (N, D), covars (N, D, D) or (N, D), transitions (N, 3) and the
// topology), Baum-Welch's settings as EmOptions and its outcome as EmResult;
// the covariance type and the forward algorithm are enums.
#include "rpdhmm/hmm.hpp"

#include <initializer_list>

#include "bindings.hpp"
#if PYBIND11_VERSION_MAJOR >= 3
#include <pybind11/native_enum.h>
#endif

namespace rpdhmm {
namespace python {

namespace {

using IndexArray = py::array_t<std::int64_t, py::array::c_style | py::array::forcecast>;

Eigen::Map<const RowMatrixXd> matrix_of(const DoubleArray& a, const char* function,
                                        const char* argument) {
  RPDHMM_CHECK_ARG(a.ndim() == 2, function, argument, "a 2-D array", "shape " << shape_of(a));
  return Eigen::Map<const RowMatrixXd>(a.data(), a.shape(0), a.shape(1));
}

Eigen::Map<const IndexVector> lengths_of(const IndexArray& a, const char* function) {
  RPDHMM_CHECK_ARG(a.ndim() == 1, function, "lengths", "a 1-D array of sequence lengths",
                   "shape " << shape_of(a));
  static_assert(sizeof(Index) == sizeof(std::int64_t), "Index is 64-bit");
  return Eigen::Map<const IndexVector>(reinterpret_cast<const Index*>(a.data()), a.shape(0));
}

// (N, D, D) for full covariances, (N, D) for diagonal ones, into the kernels' layout.
RowMatrixXd covars_of(const DoubleArray& covars, CovarianceType type, const char* function) {
  if (type == CovarianceType::kFull) return block_stack(covars, function, "covars");
  return matrix_of(covars, function, "covars");
}

py::object covars_array(const HmmParams& p) {
  if (p.covariance_type == CovarianceType::kFull) return to_block_array(p.covars, p.dim());
  return py::cast(p.covars);
}

// The name of the type of o ("ndarray", "NoneType"), for messages.
std::string type_name(const py::handle& o) {
  return py::str(py::type::of(o).attr("__name__")).cast<std::string>();
}

py::array_t<std::int64_t> index_array(const IndexVector& v) {
  py::array_t<std::int64_t> out(v.size());
  std::copy(v.data(), v.data() + v.size(), out.mutable_data());
  return out;
}

py::array_t<std::int64_t> index_matrix(const RowMatrixXi& m) {
  py::array_t<std::int64_t> out({m.rows(), m.cols()});
  std::copy(m.data(), m.data() + m.size(), out.mutable_data());
  return out;
}

// The sequences of one kernel call: X (T, D) and its lengths.
struct SequencesArg {
  Eigen::Map<const RowMatrixXd> X;
  Eigen::Map<const IndexVector> lengths;
};

SequencesArg sequences_of(const DoubleArray& X, const IndexArray& lengths, const char* function) {
  return {matrix_of(X, function, "X"), lengths_of(lengths, function)};
}

// A C++ enum as a Python enum.Enum (pybind11 >= 3; a pybind11 enum before).
template <class E>
struct EnumValue {
  const char* name;
  E value;
  const char* doc;
};

template <class E>
void def_enum(py::module_& m, const char* name, const char* doc,
              std::initializer_list<EnumValue<E>> values) {
#if PYBIND11_VERSION_MAJOR >= 3
  py::native_enum<E> e(m, name, "enum.Enum", doc);
  for (const EnumValue<E>& v : values) e.value(v.name, v.value, v.doc);
  e.finalize();
#else
  py::enum_<E> e(m, name, doc);
  for (const EnumValue<E>& v : values) e.value(v.name, v.value, v.doc);
#endif
}

// A kernel on the sequences of X, kernel(params, X, lengths, extra...), as
// a binding: X and lengths checked and mapped with the GIL held, the kernel
// run without it.
template <class Result, class... Extra>
auto on_sequences(const char* function, Result (*kernel)(const HmmParams&, const MatrixCRef&,
                                                         const IndexVectorCRef&, Extra...)) {
  return [function, kernel](const HmmParams& p, const DoubleArray& X, const IndexArray& lengths,
                            Extra... extra) {
    const SequencesArg s = sequences_of(X, lengths, function);
    py::gil_scoped_release release;
    return kernel(p, s.X, s.lengths, extra...);
  };
}

}  // namespace

void bind_hmm(py::module_& m) {
  def_enum<CovarianceType>(m, "CovarianceType", "Shape of the state covariances.",
                           {{"full", CovarianceType::kFull, "Sigma_i is a full D x D matrix."},
                            {"diag", CovarianceType::kDiagonal, "Sigma_i is diagonal."}});
  def_enum<ForwardAlgorithm>(
      m, "ForwardAlgorithm", "How forward-backward is computed.",
      {{"scaled", ForwardAlgorithm::kScaled,
        "Scaled recursion, recomputed in log space where it loses precision."},
       {"log", ForwardAlgorithm::kLog, "Log space throughout (slower, reference)."}});

  py::class_<HmmParams>(m, "HmmParams",
                        "The parameters of a left-to-right Gaussian HMM (eq. 8): means (N, D), "
                        "covars (N, D, D) or (N, D) diagonals, transitions (N, 3) "
                        "[stay, next, skip] and the topology. Shapes are checked here, values "
                        "by the kernels (or check()).")
      .def(py::init([](const DoubleArray& means, const DoubleArray& covars,
                       const DoubleArray& transitions, CovarianceType covariance_type,
                       bool allow_skip, bool end_in_last_state) {
             HmmParams p;
             p.covariance_type = covariance_type;
             p.allow_skip = allow_skip;
             p.end_in_last_state = end_in_last_state;
             p.means = matrix_of(means, "HmmParams", "means");
             p.covars = covars_of(covars, covariance_type, "HmmParams");
             p.transitions = matrix_of(transitions, "HmmParams", "transitions");
             return p;
           }),
           py::arg("means"), py::arg("covars"), py::arg("transitions"),
           py::arg_v("covariance_type", CovarianceType::kFull, "CovarianceType.full"),
           py::arg("allow_skip") = false, py::arg("end_in_last_state") = true)
      .def_property_readonly(
          "means", [](const HmmParams& p) { return p.means; }, "(N, D); row i is mu_i.")
      .def_property_readonly("covars", &covars_array,
                             "(N, D, D) for 'full', (N, D) variances for 'diag'.")
      .def_property_readonly(
          "transitions", [](const HmmParams& p) { return p.transitions; },
          "(N, 3): a(i,i), a(i,i+1), a(i,i+2).")
      .def_readonly("covariance_type", &HmmParams::covariance_type)
      .def_readonly("allow_skip", &HmmParams::allow_skip, "Whether a(i,i+2) may be non-zero.")
      .def_readonly("end_in_last_state", &HmmParams::end_in_last_state,
                    "Whether paths must end in state N.")
      .def_property_readonly("n_states", &HmmParams::n_states, "N.")
      .def_property_readonly("dim", &HmmParams::dim, "D.")
      .def(
          "check",
          [](const HmmParams& p, const std::string& function) {
            check_params(p, function.c_str());
          },
          py::arg("function"),
          "Raise ValueError (naming `function`) unless the parameters form a valid model.")
      .def("__repr__", [](const HmmParams& p) {
        return "HmmParams(n_states=" + std::to_string(p.n_states()) +
               ", dim=" + std::to_string(p.dim()) + ", covariance_type=" +
               (p.covariance_type == CovarianceType::kFull ? "full" : "diag") +
               ", allow_skip=" + (p.allow_skip ? "True" : "False") +
               ", end_in_last_state=" + (p.end_in_last_state ? "True" : "False") + ")";
      });

  // final_estep takes a bool only (True, False or a numpy.bool_), in the
  // constructor and the setter: 0, 1 or None are refused with a TypeError.
  py::class_<EmOptions>(m, "EmOptions", "Options of Baum-Welch.")
      .def(py::init([](int n_iter, double tol, double covar_floor, int n_threads,
                       bool final_estep) {
             EmOptions o;
             o.n_iter = n_iter;
             o.tol = tol;
             o.covar_floor = covar_floor;
             o.n_threads = n_threads;
             o.final_estep = final_estep;
             return o;
           }),
           py::arg("n_iter") = EmOptions().n_iter, py::arg("tol") = EmOptions().tol,
           py::arg("covar_floor") = EmOptions().covar_floor,
           py::arg("n_threads") = EmOptions().n_threads, py::kw_only(),
           py::arg("final_estep").noconvert() = EmOptions().final_estep)
      .def_readwrite("n_iter", &EmOptions::n_iter, "Maximum number of M-steps.")
      .def_readwrite("tol", &EmOptions::tol,
                     "Stop when the log-likelihood improves by less than tol nats per frame.")
      .def_readwrite("covar_floor", &EmOptions::covar_floor,
                     "Relative covariance floor, applied after every M-step.")
      .def_readwrite("n_threads", &EmOptions::n_threads,
                     "Threads over sequences; <= 0 uses every core.")
      .def_property(
          "final_estep", [](const EmOptions& o) { return o.final_estep; },
          py::cpp_function([](EmOptions& o, bool value) { o.final_estep = value; },
                           py::name("final_estep"), py::arg("self"),
                           py::arg("value").noconvert()),
          "Whether a run that reaches n_iter M-steps ends with the forward pass that only "
          "scores the returned parameters. False skips it: the same parameters, n_iter "
          "log-likelihoods (the last of the parameters before the last M-step), converged "
          "False. A run stopped by tol, or with n_iter = 0, is unaffected.")
      .def("__repr__", [](const EmOptions& o) {
        return "EmOptions(n_iter=" + std::to_string(o.n_iter) +
               ", tol=" + py::repr(py::float_(o.tol)).cast<std::string>() +
               ", covar_floor=" + py::repr(py::float_(o.covar_floor)).cast<std::string>() +
               ", n_threads=" + std::to_string(o.n_threads) +
               ", final_estep=" + (o.final_estep ? "True" : "False") + ")";
      });

  py::class_<EmResult>(m, "EmResult",
                       "The outcome of Baum-Welch: convergence is a value, not an exception.")
      .def_readonly("params", &EmResult::params, "The fitted parameters.")
      .def_property_readonly(
          "log_likelihoods",
          [](const EmResult& r) {
            return VectorXd(Eigen::Map<const VectorXd>(
                r.log_likelihoods.data(), static_cast<Index>(r.log_likelihoods.size())));
          },
          "Total log-likelihood after k M-steps (k = 0: the initial model); the last is that "
          "of params, except after n_iter M-steps with EmOptions.final_estep False (then "
          "n_iter entries, params not scored).")
      .def_readonly("n_iter", &EmResult::n_iter, "M-steps performed.")
      .def_readonly("log_space_esteps", &EmResult::log_space_esteps,
                    "Sequence E-steps (one per sequence and pass) that took log space: the "
                    "scaled recursion did not stand on them; for a leave-one-out fold also "
                    "those of the shared E-step's other sequences.")
      .def_readonly("converged", &EmResult::converged,
                    "Whether the tolerance was met before n_iter M-steps.");

  py::class_<Posteriors>(m, "Posteriors", "State posteriors and per-sequence log-likelihoods.")
      .def_readonly("posteriors", &Posteriors::posteriors, "(T, N); each row sums to one.")
      .def_readonly("log_likelihoods", &Posteriors::log_likelihoods, "One per sequence.")
      .def_property_readonly(
          "recursions", [](const Posteriors& p) { return index_array(p.recursions); },
          "(L,) how each sequence was computed: 0 the scaled recursion, 1 log space (asked "
          "for, or the scaled recursion did not stand on that sequence).");

  py::class_<Alignment>(m, "Alignment", "The Viterbi path of every sequence.")
      .def_property_readonly(
          "states", [](const Alignment& a) { return index_array(a.states); },
          "(T,) 0-based states, -1 for a sequence without an admissible path.")
      .def_readonly("log_likelihoods", &Alignment::log_likelihoods,
                    "log P(X_l, q*_l | lambda), one per sequence.")
      .def_property_readonly(
          "durations", [](const Alignment& a) { return index_matrix(a.durations); },
          "(L, N): frames spent in each state.");

  m.def("hmm_min_sequence_length", &min_sequence_length, py::arg("n_states"), py::arg("allow_skip"),
        py::arg("end_in_last_state"), "Shortest sequence the topology can score.");

  m.def(
      "hmm_log_likelihoods_of",
      [](const HmmParams& p, const py::sequence& sequences, int n_threads,
         ForwardAlgorithm algorithm) {
        const char* fn = "log_likelihoods";
        RPDHMM_CHECK_ARG(!py::isinstance<py::str>(sequences) &&
                             !py::isinstance<py::bytes>(sequences),
                         fn, "sequences", "a list of (T, D) arrays",
                         type_name(sequences));
        // The arrays (float64, C order: a copy only where the input is not)
        // stay alive until the kernel returns.
        const py::object contiguous = py::module_::import("numpy").attr("ascontiguousarray");
        std::vector<DoubleArray> arrays;
        arrays.reserve(sequences.size());
        for (size_t l = 0; l < sequences.size(); ++l) {
          const py::object item = sequences[l];
          if (py::isinstance<DoubleArray>(item)) {  // float64 in C order already
            DoubleArray a = py::reinterpret_borrow<DoubleArray>(item);
            RPDHMM_CHECK_ARG(a.ndim() == 2, fn, "sequences", "a list of (T, D) arrays",
                             "ndarray of shape " << shape_of(a) << " at position " << l);
            arrays.push_back(std::move(a));
            continue;
          }
          py::object converted;
          try {
            converted = contiguous(item, py::arg("dtype") = "float64");
          } catch (py::error_already_set& e) {
            // Not convertible to numbers: say so, with numpy's reason;
            // anything else (out of memory, an interrupt) goes on as it came.
            if (!e.matches(PyExc_TypeError) && !e.matches(PyExc_ValueError) &&
                !e.matches(PyExc_OverflowError))
              throw;
            std::string what = type_name(item);
            if (py::hasattr(item, "dtype"))
              what += " of dtype " + py::str(item.attr("dtype")).cast<std::string>();
            const std::string why = py::str(e.value()).cast<std::string>().substr(0, 120);
            RPDHMM_CHECK_ARG(false, fn, "sequences", "a list of (T, D) arrays of numbers",
                             what << " at position " << l << " (" << why << ")");
          }
          DoubleArray a = DoubleArray::ensure(converted);  // float64, C order: no copy
          RPDHMM_CHECK_ARG(a && a.ndim() == 2, fn, "sequences", "a list of (T, D) arrays",
                           type_name(item)
                               << " of shape " << (a ? shape_of(a) : std::string("?"))
                               << " as an array, at position " << l);
          arrays.push_back(std::move(a));
        }
        std::vector<SequenceView> views;
        views.reserve(arrays.size());
        for (const DoubleArray& a : arrays)
          views.emplace_back(a.data(), a.shape(0), a.shape(1), Eigen::OuterStride<>(a.shape(1)));
        py::gil_scoped_release release;
        return VectorXd(log_likelihoods(p, views, n_threads, algorithm));
      },
      py::arg("params"), py::arg("sequences"), py::arg("n_threads") = 1,
      py::arg_v("algorithm", ForwardAlgorithm::kScaled, "ForwardAlgorithm.scaled"),
      "hmm_log_likelihoods of sequences held apart (a list of (T, D) arrays): the same "
      "values, bit for bit, as for their concatenation, without making it.");

  m.def("hmm_log_likelihoods", on_sequences("log_likelihoods", &log_likelihoods), py::arg("params"),
        py::arg("X"), py::arg("lengths"), py::arg("n_threads") = 1,
        py::arg_v("algorithm", ForwardAlgorithm::kScaled, "ForwardAlgorithm.scaled"),
        "Forward log-likelihood of every sequence (paths end in state N with "
        "end_in_last_state).");
  m.def("hmm_posteriors", on_sequences("posteriors", &posteriors), py::arg("params"), py::arg("X"),
        py::arg("lengths"), py::arg("n_threads") = 1,
        py::arg_v("algorithm", ForwardAlgorithm::kScaled, "ForwardAlgorithm.scaled"),
        "Forward-backward posteriors of every frame and per-sequence log-likelihoods.");
  m.def("hmm_viterbi", on_sequences("viterbi", &viterbi), py::arg("params"), py::arg("X"),
        py::arg("lengths"), py::arg("n_threads") = 1,
        "Viterbi alignment of every sequence: states, log-likelihoods, durations.");

  m.def(
      "hmm_uniform_segmentation",
      [](const DoubleArray& X, const IndexArray& lengths, Index n_states,
         CovarianceType covariance_type, bool allow_skip, bool end_in_last_state,
         double covar_floor) {
        const SequencesArg s = sequences_of(X, lengths, "uniform_segmentation");
        py::gil_scoped_release release;
        return uniform_segmentation(s.X, s.lengths, n_states, covariance_type, allow_skip,
                                    end_in_last_state, covar_floor);
      },
      py::arg("X"), py::arg("lengths"), py::arg("n_states"), py::arg("covariance_type"),
      py::arg("allow_skip"), py::arg("end_in_last_state"), py::arg("covar_floor"),
      "Initial parameters by uniform temporal segmentation.");

  m.def(
      "hmm_apply_covariance_floor",
      [](HmmParams p, const VectorXd& variances, double floor) {
        apply_covariance_floor(p, variances, floor);
        return p;
      },
      py::arg("params"), py::arg("variances"), py::arg("floor"),
      "A copy of the parameters with the relative covariance floor applied.");

  m.def("hmm_fit_em", on_sequences("fit_em", &fit_em), py::arg("params"), py::arg("X"),
        py::arg("lengths"), py::arg("options"), "Baum-Welch from the given parameters.");
  m.def("hmm_leave_one_out", on_sequences("leave_one_out", &leave_one_out), py::arg("params"),
        py::arg("X"), py::arg("lengths"), py::arg("options"),
        "Approximate leave-one-out models: for each sequence, the M-step of the other "
        "sequences' statistics under the given model, then options.n_iter EM iterations on "
        "them; one EmResult per sequence.");
}

}  // namespace python
}  // namespace rpdhmm
