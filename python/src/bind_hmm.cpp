// Bindings for rpdhmm/hmm.hpp. Model parameters cross as plain arrays:
// means (N, D), covars (N, D, D) or (N, D), transitions (N, 3).
#include "rpdhmm/hmm.hpp"

#include "bindings.hpp"

namespace rpdhmm {
namespace python {

namespace {

using IndexArray = py::array_t<std::int64_t, py::array::c_style | py::array::forcecast>;

CovarianceType covariance_type_of(const std::string& s, const char* function) {
  if (s == "full") return CovarianceType::kFull;
  if (s == "diag") return CovarianceType::kDiagonal;
  RPDHMM_CHECK_ARG(false, function, "covariance_type", "'full' or 'diag'", "'" << s << "'");
  return CovarianceType::kFull;
}

ForwardAlgorithm algorithm_of(const std::string& s, const char* function) {
  if (s == "scaled") return ForwardAlgorithm::kScaled;
  if (s == "log") return ForwardAlgorithm::kLog;
  RPDHMM_CHECK_ARG(false, function, "algorithm", "'scaled' or 'log'", "'" << s << "'");
  return ForwardAlgorithm::kScaled;
}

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

HmmParams params_of(const DoubleArray& means, const DoubleArray& covars,
                    const DoubleArray& transitions, const std::string& covariance_type,
                    bool allow_skip, bool end_in_last_state, const char* function) {
  HmmParams p;
  p.covariance_type = covariance_type_of(covariance_type, function);
  p.allow_skip = allow_skip;
  p.end_in_last_state = end_in_last_state;
  p.means = matrix_of(means, function, "means");
  if (p.covariance_type == CovarianceType::kFull)
    p.covars = block_stack(covars, function, "covars");
  else
    p.covars = matrix_of(covars, function, "covars");
  p.transitions = matrix_of(transitions, function, "transitions");
  return p;
}

py::object covars_array(const HmmParams& p) {
  if (p.covariance_type == CovarianceType::kFull) return to_block_array(p.covars, p.dim());
  return py::cast(p.covars);
}

py::dict params_dict(const HmmParams& p) {
  py::dict d;
  d["means"] = py::cast(p.means);
  d["covars"] = covars_array(p);
  d["transitions"] = py::cast(p.transitions);
  return d;
}

EmOptions em_options(int n_iter, double tol, double covar_floor, int n_threads) {
  EmOptions o;
  o.n_iter = n_iter;
  o.tol = tol;
  o.covar_floor = covar_floor;
  o.n_threads = n_threads;
  return o;
}

// The fitted arrays, log_likelihoods, n_iter and converged of one EM result.
py::dict em_result_dict(const EmResult& r) {
  py::dict d = params_dict(r.params);
  d["log_likelihoods"] = py::cast(r.log_likelihoods);
  d["n_iter"] = r.n_iter;
  d["converged"] = r.converged;
  return d;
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

#define RPDHMM_PARAM_ARGS                                                                  \
  py::arg("means"), py::arg("covars"), py::arg("transitions"), py::arg("covariance_type"), \
      py::arg("allow_skip"), py::arg("end_in_last_state")

}  // namespace

void bind_hmm(py::module_& m) {
  m.def(
      "hmm_min_sequence_length",
      [](Index n_states, bool allow_skip, bool end_in_last_state) {
        return min_sequence_length(n_states, allow_skip, end_in_last_state);
      },
      py::arg("n_states"), py::arg("allow_skip"), py::arg("end_in_last_state"),
      "Shortest sequence the topology can score.");

  m.def(
      "hmm_check_params",
      [](const DoubleArray& means, const DoubleArray& covars, const DoubleArray& transitions,
         const std::string& type, bool skip, bool end, const std::string& function) {
        const HmmParams p =
            params_of(means, covars, transitions, type, skip, end, function.c_str());
        check_params(p, function.c_str());
      },
      RPDHMM_PARAM_ARGS, py::arg("function"),
      "Raise ValueError (naming `function`) unless the parameters form a valid model.");

  m.def(
      "hmm_log_likelihoods",
      [](const DoubleArray& means, const DoubleArray& covars, const DoubleArray& transitions,
         const std::string& type, bool skip, bool end, const DoubleArray& X,
         const IndexArray& lengths, int n_threads, const std::string& algorithm) {
        const char* fn = "log_likelihoods";
        const HmmParams p = params_of(means, covars, transitions, type, skip, end, fn);
        const auto x = matrix_of(X, fn, "X");
        const auto len = lengths_of(lengths, fn);
        const ForwardAlgorithm alg = algorithm_of(algorithm, fn);
        VectorXd ll;
        {
          py::gil_scoped_release release;
          ll = log_likelihoods(p, x, len, n_threads, alg);
        }
        return ll;
      },
      RPDHMM_PARAM_ARGS, py::arg("X"), py::arg("lengths"), py::arg("n_threads") = 1,
      py::arg("algorithm") = "scaled",
      "Forward log-likelihood of every sequence (paths end in state N with end_in_last_state).");

  m.def(
      "hmm_posteriors",
      [](const DoubleArray& means, const DoubleArray& covars, const DoubleArray& transitions,
         const std::string& type, bool skip, bool end, const DoubleArray& X,
         const IndexArray& lengths, int n_threads, const std::string& algorithm) {
        const char* fn = "posteriors";
        const HmmParams p = params_of(means, covars, transitions, type, skip, end, fn);
        const auto x = matrix_of(X, fn, "X");
        const auto len = lengths_of(lengths, fn);
        const ForwardAlgorithm alg = algorithm_of(algorithm, fn);
        Posteriors r;
        {
          py::gil_scoped_release release;
          r = posteriors(p, x, len, n_threads, alg);
        }
        return py::make_tuple(r.posteriors, r.log_likelihoods);
      },
      RPDHMM_PARAM_ARGS, py::arg("X"), py::arg("lengths"), py::arg("n_threads") = 1,
      py::arg("algorithm") = "scaled", "(posteriors (T, N), per-sequence log-likelihoods).");

  m.def(
      "hmm_viterbi",
      [](const DoubleArray& means, const DoubleArray& covars, const DoubleArray& transitions,
         const std::string& type, bool skip, bool end, const DoubleArray& X,
         const IndexArray& lengths, int n_threads) {
        const char* fn = "viterbi";
        const HmmParams p = params_of(means, covars, transitions, type, skip, end, fn);
        const auto x = matrix_of(X, fn, "X");
        const auto len = lengths_of(lengths, fn);
        Alignment a;
        {
          py::gil_scoped_release release;
          a = viterbi(p, x, len, n_threads);
        }
        return py::make_tuple(index_array(a.states), a.log_likelihoods, index_matrix(a.durations));
      },
      RPDHMM_PARAM_ARGS, py::arg("X"), py::arg("lengths"), py::arg("n_threads") = 1,
      "(states (T,), per-sequence Viterbi log-likelihoods, durations (L, N)).");

  m.def(
      "hmm_uniform_segmentation",
      [](const DoubleArray& X, const IndexArray& lengths, Index n_states, const std::string& type,
         bool skip, bool end, double covar_floor) {
        const char* fn = "uniform_segmentation";
        const auto x = matrix_of(X, fn, "X");
        const auto len = lengths_of(lengths, fn);
        const CovarianceType t = covariance_type_of(type, fn);
        HmmParams p;
        {
          py::gil_scoped_release release;
          p = uniform_segmentation(x, len, n_states, t, skip, end, covar_floor);
        }
        return params_dict(p);
      },
      py::arg("X"), py::arg("lengths"), py::arg("n_states"), py::arg("covariance_type"),
      py::arg("allow_skip"), py::arg("end_in_last_state"), py::arg("covar_floor"),
      "Initial parameters by uniform temporal segmentation, as a dict of arrays.");

  m.def(
      "hmm_feature_variances",
      [](const DoubleArray& X) {
        return feature_variances(matrix_of(X, "feature_variances", "X"));
      },
      py::arg("X"), "Per-feature variances of X (the covariance floor's reference).");

  m.def(
      "hmm_apply_covariance_floor",
      [](const DoubleArray& means, const DoubleArray& covars, const DoubleArray& transitions,
         const std::string& type, bool skip, bool end, const VectorXd& variances, double floor) {
        HmmParams p =
            params_of(means, covars, transitions, type, skip, end, "apply_covariance_floor");
        apply_covariance_floor(p, variances, floor);
        return covars_array(p);
      },
      RPDHMM_PARAM_ARGS, py::arg("variances"), py::arg("floor"),
      "The covariances with the relative floor applied.");

  m.def(
      "hmm_fit_em",
      [](const DoubleArray& means, const DoubleArray& covars, const DoubleArray& transitions,
         const std::string& type, bool skip, bool end, const DoubleArray& X,
         const IndexArray& lengths, int n_iter, double tol, double covar_floor, int n_threads) {
        const char* fn = "fit_em";
        const HmmParams p = params_of(means, covars, transitions, type, skip, end, fn);
        const auto x = matrix_of(X, fn, "X");
        const auto len = lengths_of(lengths, fn);
        const EmOptions o = em_options(n_iter, tol, covar_floor, n_threads);
        EmResult r;
        {
          py::gil_scoped_release release;
          r = fit_em(p, x, len, o);
        }
        return em_result_dict(r);
      },
      RPDHMM_PARAM_ARGS, py::arg("X"), py::arg("lengths"), py::arg("n_iter"), py::arg("tol"),
      py::arg("covar_floor"), py::arg("n_threads") = 1,
      "Baum-Welch from the given parameters; returns a dict of the fitted arrays, "
      "log_likelihoods (after 0..n_iter M-steps), n_iter and converged.");

  m.def(
      "hmm_leave_one_out",
      [](const DoubleArray& means, const DoubleArray& covars, const DoubleArray& transitions,
         const std::string& type, bool skip, bool end, const DoubleArray& X,
         const IndexArray& lengths, int n_iter, double tol, double covar_floor, int n_threads) {
        const char* fn = "leave_one_out";
        const HmmParams p = params_of(means, covars, transitions, type, skip, end, fn);
        const auto x = matrix_of(X, fn, "X");
        const auto len = lengths_of(lengths, fn);
        const EmOptions o = em_options(n_iter, tol, covar_floor, n_threads);
        std::vector<EmResult> rs;
        {
          py::gil_scoped_release release;
          rs = leave_one_out(p, x, len, o);
        }
        py::list out;
        for (const EmResult& r : rs) out.append(em_result_dict(r));
        return out;
      },
      RPDHMM_PARAM_ARGS, py::arg("X"), py::arg("lengths"), py::arg("n_iter"), py::arg("tol"),
      py::arg("covar_floor"), py::arg("n_threads") = 1,
      "Approximate leave-one-out models: for each sequence, the M-step of the other "
      "sequences' statistics under the given model, then n_iter EM iterations on them; "
      "a list of dicts as hmm_fit_em returns.");
}

}  // namespace python
}  // namespace rpdhmm
