// rpdhmm/hmm.hpp - left-to-right Gaussian HMMs: likelihood, alignment and EM (paper eq. 8-9).
//
// Each verb is an N-state left-to-right HMM lambda = (pi, A, b) over feature
// frames xi_t (eq. 3, D = 3m entries, any D works). Topology:
//   - start in state 1: pi = (1, 0, ..., 0);
//   - from state i only i (self-loop), i+1 (next) and, when skips are
//     allowed, i+2; the last state only loops;
//   - end in state N: with `end_in_last_state` (the default) every
//     likelihood, posterior and alignment is over the paths with q_T = N,
//     i.e. P(X, q_T = N | lambda); there is no exit probability. Without it
//     the paths may end anywhere (hmmlearn's convention).
// b_i is one Gaussian N(mu_i, Sigma_i), full or diagonal.
//
// The transition matrix is never stored dense: `transitions` is N x 3 with
// columns a(i,i), a(i,i+1), a(i,i+2); entries outside the topology are zero.
// Forward-backward therefore costs O(T N) besides the emissions.
//
// Several sequences travel as one concatenated X (sum(lengths) x D) and their
// lengths; there is no padding. Sequences are processed in parallel (one
// sequence per task) and every sum over sequences is taken in sequence order,
// so results do not depend on the number of threads.
//
// Numerics. Forward-backward is Rabiner's scaled recursion with a per-frame
// emission offset (the largest log-density of the states a path can occupy):
// no underflow or overflow on sequences of any length. A sequence on which
// the scaled recursion may have lost precision is recomputed in log space,
// which is also available directly (ForwardAlgorithm::kLog): a scale factor
// below 1e-250, posteriors that do not sum to one within 1e-8, or states
// whose scaled values fell below 1e-280 (underflowed, or flushed to zero)
// and whose paths the backward pass finds could carry more than 1e-14 of the
// likelihood (data far from the model: outliers, a sequence that returns to
// earlier states). Scores (log_likelihoods) run the same backward check, so
// they keep 2 T (N' + 4) values per sequence (N' = N rounded up to a
// multiple of 4), as posteriors do; a sequence with more than 2^22 of them
// (T > 349,525 at N = 8) is scored in log space, in O(N) memory. The log-space recursion normalises each frame, so its
// posteriors keep the precision of the log-densities whatever |log P|.
// Posteriors::recursions and EmResult::log_space_esteps say which sequences
// took log space.
#pragma once

#include <vector>

#include "rpdhmm/fwd.hpp"

namespace rpdhmm {

/// A vector of indices (states of a frame, sequence lengths).
using IndexVector = Eigen::Matrix<Index, Eigen::Dynamic, 1>;
/// A row-major matrix of indices (durations: sequences x states).
using RowMatrixXi = Eigen::Matrix<Index, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

/// Shape of the state covariances.
enum class CovarianceType {
  kFull,      ///< Sigma_i is a full D x D matrix.
  kDiagonal,  ///< Sigma_i is diagonal.
};

/// How forward-backward is computed.
enum class ForwardAlgorithm {
  kScaled,  ///< Scaled recursion, recomputed in log space where it loses precision.
  kLog,     ///< Log space throughout (slower, reference).
};

/// How forward-backward computed one sequence (Posteriors::recursions).
enum class Recursion {
  kScaled = 0,  ///< The scaled recursion (it stood: see the file comment).
  kLog = 1,     ///< Log space (asked for, or the scaled recursion did not stand).
};

/// The parameters of a left-to-right Gaussian HMM (eq. 8), as plain arrays.
struct HmmParams {
  /// N x D; row i is mu_i.
  RowMatrixXd means;
  /// kFull: (N*D) x D block column, rows [i*D, (i+1)*D) hold Sigma_i.
  /// kDiagonal: N x D, row i holds the diagonal of Sigma_i.
  RowMatrixXd covars;
  /// N x 3: a(i,i), a(i,i+1), a(i,i+2). Rows sum to one; a(i,i+1) = 0 for the
  /// last state, a(i,i+2) = 0 for the last two states and without skips.
  RowMatrixXd transitions;
  CovarianceType covariance_type = CovarianceType::kFull;
  /// Whether a(i,i+2) may be non-zero.
  bool allow_skip = false;
  /// Whether paths must end in state N (see the file comment).
  bool end_in_last_state = true;

  Index n_states() const { return means.rows(); }
  Index dim() const { return means.cols(); }
};

/// Shortest sequence the topology can score: N frames without skips,
/// 1 + ceil((N-1)/2) with skips, 1 when paths may end in any state.
/// Needs n_states >= 1.
Index min_sequence_length(Index n_states, bool allow_skip, bool end_in_last_state);

/// Throws std::invalid_argument (naming `function`) unless `params` is a
/// valid model: consistent shapes, finite values, symmetric positive definite
/// covariances, transition rows that are probability vectors (within 1e-6)
/// with zeros outside the topology, a CovarianceType value, sizes whose
/// product fits in an Index. `function` must not be null.
void check_params(const HmmParams& params, const char* function);

/// Per-sequence log-likelihoods log P(X_l | lambda) by the forward algorithm
/// (log P(X_l, q_T = N | lambda) with `end_in_last_state`). A sequence with no
/// admissible path gets -inf. `n_threads` <= 0 uses every core.
VectorXd log_likelihoods(const HmmParams& params, const MatrixCRef& X,
                         const IndexVectorCRef& lengths, int n_threads = 1,
                         ForwardAlgorithm algorithm = ForwardAlgorithm::kScaled);

/// A sequence held apart: a view of (T, D) row-major frames, rows at any
/// stride (no copy is made).
using SequenceView = Eigen::Map<const RowMatrixXd, 0, Eigen::OuterStride<>>;

/// The same for sequences held apart, each a (T_l, D) view whose data outlive
/// the call: the same values, bit for bit, as for their concatenation,
/// without making it.
VectorXd log_likelihoods(const HmmParams& params, const std::vector<SequenceView>& sequences,
                         int n_threads = 1,
                         ForwardAlgorithm algorithm = ForwardAlgorithm::kScaled);

/// State posteriors gamma_t(i) = P(q_t = i | X_l, lambda) and the forward
/// log-likelihood of each sequence.
struct Posteriors {
  RowMatrixXd posteriors;    ///< sum(lengths) x N; each row sums to one.
  VectorXd log_likelihoods;  ///< one per sequence.
  IndexVector recursions;    ///< one per sequence: its Recursion, as an integer.
};

/// Forward-backward posteriors of every frame. Throws if a sequence has no
/// admissible path.
Posteriors posteriors(const HmmParams& params, const MatrixCRef& X, const IndexVectorCRef& lengths,
                      int n_threads = 1, ForwardAlgorithm algorithm = ForwardAlgorithm::kScaled);

/// The most likely state path of each sequence (Viterbi).
struct Alignment {
  IndexVector states;        ///< sum(lengths) states, 0-based, one per frame.
  VectorXd log_likelihoods;  ///< log P(X_l, q*_l | lambda), one per sequence.
  RowMatrixXi durations;     ///< sequences x N: frames spent in each state.
};

/// Viterbi alignment of every sequence (ending in state N with
/// `end_in_last_state`). A sequence with no admissible path gets -inf and
/// states -1.
Alignment viterbi(const HmmParams& params, const MatrixCRef& X, const IndexVectorCRef& lengths,
                  int n_threads = 1);

/// d_i of eq. 9: the mean over sequences of the Viterbi durations of state i
/// (durations: at least one row and one column, entries >= 0). Deprecated,
/// removed in the next release: the column means of Alignment::durations.
[[deprecated("the column means of Alignment::durations")]] VectorXd average_durations(
    const RowMatrixXi& durations);

/// Per-feature variances of all frames of X, the reference of the covariance
/// floor. A feature that does not vary gets 1e-10 times the largest variance;
/// throws if no feature varies or a variance overflows the double range.
VectorXd feature_variances(const MatrixCRef& X);

/// The covariance floor, relative to each feature's global variance v:
/// with S = diag(sqrt(v)), every eigenvalue of S^-1 Sigma_i S^-1 is raised to
/// at least `floor` (eigenvectors kept). A covariance that already satisfies
/// the bound is left bit-for-bit unchanged; for diagonal covariances the rule
/// is Sigma_i(d,d) = max(Sigma_i(d,d), floor * v(d)). It is the constrained
/// maximiser of the M-step, so EM with the floor still never decreases the
/// likelihood. `floor` = 0 leaves the covariances unchanged. Throws
/// std::invalid_argument unless `params` has N >= 1 states of dimension
/// D >= 1 (means N x D) with finite covariances of the matching shape
/// (N*D x D or N x D), `variances` D finite values > 0 and `floor` finite >= 0;
/// transitions are not read.
void apply_covariance_floor(HmmParams& params, const VectorXd& variances, double floor);

/// Initial parameters by uniform temporal segmentation: frame t of a
/// sequence of length T belongs to state floor(t N / T); means and
/// covariances are those of the pooled segments (then floored), and with
/// mean segment duration d_i, a(i,i) = d_i / (d_i + 1) and the rest of the
/// row goes to i+1 (to i+1 and i+2 in proportions 0.9 / 0.1 with skips).
/// Every sequence needs at least N frames.
HmmParams uniform_segmentation(const MatrixCRef& X, const IndexVectorCRef& lengths, Index n_states,
                               CovarianceType covariance_type, bool allow_skip,
                               bool end_in_last_state, double covar_floor);

/// Options of Baum-Welch.
struct EmOptions {
  /// Maximum number of M-steps.
  int n_iter = 100;
  /// Stop when the log-likelihood improves by less than tol nats per frame.
  double tol = 1e-4;
  /// Relative covariance floor (see apply_covariance_floor), applied after
  /// every M-step.
  double covar_floor = 1e-3;
  /// Threads over sequences; <= 0 uses every core.
  int n_threads = 1;
  /// Whether a run that reaches n_iter M-steps ends with one more forward
  /// pass, which only scores the returned parameters (the last entry of
  /// EmResult::log_likelihoods and the last tolerance check). false skips it:
  /// the returned parameters are the same, log_likelihoods then has n_iter
  /// entries, the last being that of the parameters before the last M-step,
  /// and converged is false. A run stopped by tol, or with n_iter = 0, is
  /// unaffected. Without that pass the returned parameters are still checked
  /// (positive definite covariances, emission range) but not scored: that a
  /// sequence has probability 0 under them is not detected.
  bool final_estep = true;
};

/// The outcome of Baum-Welch: convergence is a value, not an exception.
struct EmResult {
  HmmParams params;
  /// log_likelihoods[k]: total log-likelihood of the parameters after k
  /// M-steps (k = 0 is the initial model, always present). The last entry is
  /// that of `params` (n_iter + 1 entries), except after a run stopped at
  /// EmOptions::n_iter M-steps with EmOptions::final_estep false: then there
  /// are n_iter entries and `params` is not scored.
  std::vector<double> log_likelihoods;
  /// M-steps performed.
  int n_iter = 0;
  /// Whether the tolerance was met before n_iter M-steps.
  bool converged = false;
  /// Sequence E-steps (one per sequence and pass, the passes of log_likelihoods)
  /// that took log space: the scaled recursion did not stand on them. For a
  /// leave_one_out fold also those of the shared E-step (see there).
  Index log_space_esteps = 0;
};

/// Baum-Welch from `initial` (eq. 8 for a fixed frame). The M-step: pi and
/// the zeros of A stay fixed; a(i,j) proportional to the expected transition
/// counts; mu_i and Sigma_i the posterior-weighted mean and covariance, then
/// floored. A state with total occupancy below 1e-10 frames keeps its mean and
/// covariance (no division by zero); a row of A without expected transitions
/// keeps its values. Throws if a covariance is singular after an M-step
/// (possible only with covar_floor = 0) or a sequence has no admissible path.
EmResult fit_em(const HmmParams& initial, const MatrixCRef& X, const IndexVectorCRef& lengths,
                const EmOptions& options = EmOptions());

/// Approximate leave-one-out models from sufficient statistics. One E-step
/// under `model` gives every sequence's statistics; for each sequence l, the
/// M-step on the statistics of the *other* sequences (those of l removed, the
/// floor scaled by the others' feature variances) gives a model that has not
/// seen l, which `options.n_iter` EM iterations on the other sequences then
/// refine (0: none; `options.tol` stops them early). Result l is that model;
/// its `n_iter` counts the first M-step, its `log_likelihoods` are those of
/// the refinement (on the other sequences; empty without one), its
/// `log_space_esteps` those of the shared E-step's other sequences and of the
/// refinement.
/// Needs at least 2 sequences. It replaces L fits from scratch by one E-step
/// and L M-steps when `model` was fitted on all L sequences.
std::vector<EmResult> leave_one_out(const HmmParams& model, const MatrixCRef& X,
                                    const IndexVectorCRef& lengths,
                                    const EmOptions& options = EmOptions());

}  // namespace rpdhmm
