// The scoring API of the left-to-right HMM (rpdhmm/hmm.hpp): the checks of a
// model, forward log-likelihoods, posteriors and Viterbi alignments. The
// kernels are in hmm_kernels.cpp, Baum-Welch in hmm_em.cpp.
#include "rpdhmm/hmm.hpp"

#include <algorithm>
#include <vector>

#include "hmm_kernels.hpp"
#include "parallel.hpp"
#include "rpdhmm/check.hpp"

namespace rpdhmm {

using namespace hmm_detail;  // NOLINT(build/namespaces): the kernels of this file
using detail::parallel_for;
using detail::resolve_threads;

Index min_sequence_length(Index n_states, bool allow_skip, bool end_in_last_state) {
  RPDHMM_CHECK_ARG(n_states >= 1, "min_sequence_length", "n_states", "an integer >= 1", n_states);
  if (!end_in_last_state || n_states <= 1) return 1;
  return allow_skip ? 1 + n_states / 2 : n_states;  // 1 + ceil((N-1)/2) = 1 + floor(N/2)
}

void check_params(const HmmParams& p, const char* function) {
  RPDHMM_CHECK_ARG(function != nullptr, "check_params", "function",
                   "the name of the calling function", "a null pointer");
  check_param_values(p, function);
  prepare(p, function);  // positive definiteness
}

VectorXd log_likelihoods(const HmmParams& params, const MatrixCRef& X,
                         const IndexVectorCRef& lengths, int n_threads,
                         ForwardAlgorithm algorithm) {
  check_param_values(params, "log_likelihoods");
  const Sequences seq = check_model_sequences(params, X, lengths, "log_likelihoods");
  const Prepared m = prepare(params, "log_likelihoods");
  check_emission_range(m, feature_magnitudes(X), "log_likelihoods");
  std::vector<Worker> workers = make_workers(m, workers_for(n_threads, seq.count()));
  VectorXd ll;
  run_estep(m, X, seq, workers, algorithm, /*forward_only=*/true, nullptr, ll);
  check_log_likelihoods(ll, "log_likelihoods");
  return ll;
}

VectorXd log_likelihoods(const HmmParams& params, const std::vector<SequenceView>& sequences,
                         int n_threads, ForwardAlgorithm algorithm) {
  const char* fn = "log_likelihoods";
  check_param_values(params, fn);
  check_model_sequence_list(params, sequences, fn);
  const Prepared m = prepare(params, fn);
  VectorXd xmax = feature_magnitudes(sequences[0]);
  for (size_t l = 1; l < sequences.size(); ++l)
    xmax = xmax.cwiseMax(feature_magnitudes(sequences[l]));
  check_emission_range(m, xmax, fn);
  const Index L = static_cast<Index>(sequences.size());
  std::vector<Worker> workers = make_workers(m, workers_for(n_threads, L));
  VectorXd ll(L);
  parallel_for(L, static_cast<int>(workers.size()), [&](Index l, int w) {
    const SequenceView& S = sequences[static_cast<size_t>(l)];
    ll[l] = workers[w].score(S.data(), S.outerStride(), S.rows(), algorithm);
  });
  check_log_likelihoods(ll, fn);
  return ll;
}

Posteriors posteriors(const HmmParams& params, const MatrixCRef& X, const IndexVectorCRef& lengths,
                      int n_threads, ForwardAlgorithm algorithm) {
  check_param_values(params, "posteriors");
  const Sequences seq = check_model_sequences(params, X, lengths, "posteriors");
  const Prepared m = prepare(params, "posteriors");
  check_emission_range(m, feature_magnitudes(X), "posteriors");
  const Index L = seq.count();
  detail::checked_product("posteriors", "X", {X.rows(), m.N});
  Posteriors out;
  out.posteriors.setZero(X.rows(), m.N);
  out.log_likelihoods.resize(L);
  out.recursions.resize(L);
  const int n_workers = resolve_threads(n_threads, L);
  std::vector<Worker> workers = make_workers(m, n_workers);
  const Index stride = X.outerStride();
  parallel_for(L, n_workers, [&](Index l, int w) {
    const Index T = seq.length(l);
    out.log_likelihoods[l] =
        workers[w].estep(X.data() + seq.offsets[l] * stride, stride, T, algorithm, nullptr,
                         out.posteriors.data() + seq.offsets[l] * m.N);
    out.recursions[l] = static_cast<Index>(workers[w].recursion());
  });
  check_log_likelihoods(out.log_likelihoods, "posteriors");
  for (Index l = 0; l < L; ++l)
    RPDHMM_CHECK_ARG(out.log_likelihoods[l] > kNegInf, "posteriors", "X",
                     "sequences with an admissible state path",
                     "sequence " << l << " with probability 0 under the model");
  return out;
}

Alignment viterbi(const HmmParams& params, const MatrixCRef& X, const IndexVectorCRef& lengths,
                  int n_threads) {
  check_param_values(params, "viterbi");
  const Sequences seq = check_model_sequences(params, X, lengths, "viterbi");
  const Prepared m = prepare(params, "viterbi");
  check_emission_range(m, feature_magnitudes(X), "viterbi");
  const Index L = seq.count();
  // Back-pointers of the longest sequence (T x N) and the durations (L x N).
  detail::checked_product("viterbi", "lengths", {seq.max_length, m.N});
  detail::checked_product("viterbi", "lengths", {L, m.N});
  Alignment out;
  out.states.resize(X.rows());
  out.log_likelihoods.resize(L);
  out.durations.setZero(L, m.N);
  const int n_workers = resolve_threads(n_threads, L);
  std::vector<Worker> workers = make_workers(m, n_workers);
  const Index stride = X.outerStride();
  parallel_for(L, n_workers, [&](Index l, int w) {
    const Index T = seq.length(l), o = seq.offsets[l];
    out.log_likelihoods[l] =
        workers[w].viterbi(X.data() + o * stride, stride, T, out.states.data() + o);
    for (Index t = 0; t < T; ++t)
      if (out.states[o + t] >= 0) ++out.durations(l, out.states[o + t]);
  });
  check_log_likelihoods(out.log_likelihoods, "viterbi");
  return out;
}

VectorXd average_durations(const RowMatrixXi& durations) {
  RPDHMM_CHECK_ARG(durations.rows() >= 1 && durations.cols() >= 1, "average_durations", "durations",
                   "a (sequences, N) array with at least one row",
                   "shape " << detail::shape_str(durations.rows(), durations.cols()));
  RPDHMM_CHECK_ARG((durations.array() >= 0).all(), "average_durations", "durations",
                   "frame counts >= 0", "a negative entry");
  return durations.cast<double>().colwise().mean().transpose();
}

}  // namespace rpdhmm
