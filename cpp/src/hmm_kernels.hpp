// Private to the library: the kernels of the left-to-right HMM (rpdhmm/hmm.hpp)
// that the scoring API (hmm.cpp) and Baum-Welch (hmm_em.cpp) share: the
// sequences of a call, the model made ready for the kernels, the per-thread
// workspace with the forward-backward and Viterbi recursions on one sequence,
// and the E-step over all sequences. Defined in hmm_kernels.cpp.
#pragma once

#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "rpdhmm/hmm.hpp"

namespace rpdhmm {
namespace hmm_detail {

constexpr double kLog2Pi = 1.8378770664093454835606594728112;
constexpr double kNegInf = -std::numeric_limits<double>::infinity();
// Below this scale factor the scaled recursion is redone in log space.
constexpr double kMinScale = 1e-250;
// Posteriors of a frame must sum to one within this, or log space is used.
constexpr double kPosteriorSumTolerance = 1e-8;
// A state with less total occupancy keeps its mean and covariance.
constexpr double kMinOccupancy = 1e-10;
// Frame posteriors at or below this are left out of the M-step sums (their
// contribution is below the rounding of the sums).
constexpr double kNegligiblePosterior = 1e-15;
// Frames per block of emissions in the streaming passes.
constexpr Index kChunk = 128;
// States per register block of the emission kernel.
constexpr Index kStateBlock = 4;
// Sequences are reduced in at most this many fixed blocks (independent of threads).
constexpr Index kMaxBlocks = 64;
// A multiple of the number of doubles in every SIMD packet Eigen uses (2 for
// SSE2, 4 for AVX, 8 for AVX-512): the exp buffer is padded to it.
constexpr Index kExpPacket = 8;

// The sequences of X: offsets[l] is the first row of sequence l.
struct Sequences {
  std::vector<Index> offsets;
  Index max_length = 0;
  Index count() const { return static_cast<Index>(offsets.size()) - 1; }
  Index length(Index l) const { return offsets[l + 1] - offsets[l]; }
};

// The sequences of X after checking X (dim columns, finite) and the lengths
// (positive, at least min_length, summing to len(X)); `why` explains min_length.
Sequences check_sequences(const MatrixCRef& X, const IndexVectorCRef& lengths, Index dim,
                          Index min_length, const char* function, const char* why);

// check_sequences for the model p (its dimension and shortest admissible sequence).
Sequences check_model_sequences(const HmmParams& p, const MatrixCRef& X,
                                const IndexVectorCRef& lengths, const char* function);

// Sufficient statistics of one or more sequences.
struct Stats {
  VectorXd occupancy;  // N
  RowMatrixXd first;   // N x D: sum gamma (x - mu)
  RowMatrixXd second;  // full: (N*D) x D, diagonal: N x D; sum gamma (x - mu)(x - mu)^T
  RowMatrixXd trans;   // N x 3: expected transition counts

  void reset(Index N, Index D, bool full) {
    occupancy.setZero(N);
    first.setZero(N, D);
    second.setZero(full ? N * D : N, D);
    trans.setZero(N, 3);
  }
  void add(const Stats& o) {
    occupancy += o.occupancy;
    first += o.first;
    second += o.second;
    trans += o.trans;
  }
};

// A model made ready for the kernels: whitening factors W_i = L_i^-1
// (Sigma_i = L_i L_i^T) and the banded transitions, padded with zeros.
struct Prepared {
  Index N = 0, D = 0;
  bool full = true, end = true;
  RowMatrixXd means;
  // For state i = blk * kStateBlock + u: W_i(k, l), l <= k, at
  // wt[((blk*D + k)*D + l)*kStateBlock + u] and (W_i mu_i)(k) at
  // bias[(blk*D + k)*kStateBlock + u], so the kernel reads each block of
  // states contiguously.
  std::vector<double> wt, bias, log_norm_padded;
  Index padded_states = 0;                  // N rounded up to a multiple of kStateBlock
  VectorXd log_norm;                        // -0.5 (D log 2 pi + log det Sigma_i)
  std::vector<double> stay, next, skip;     // size N + 2, zero padded
  std::vector<double> lstay, lnext, lskip;  // their logs
};

// Checks that p's covariances are positive definite and precomputes the model.
Prepared prepare(const HmmParams& p, const char* function);

// Largest |x_d| of every feature d of X (finite, at least one frame).
VectorXd feature_magnitudes(const MatrixCRef& X);

// The emission kernel computes z = W_i x - W_i mu_i term by term; refuse
// frames for which a partial sum could overflow (it would then meet inf -
// inf): |W_i mu_i|_k + sum_l |W_i(k, l)| max|x_l| must stay below half the
// double range. O(N D^2), once per call; `xmax` from feature_magnitudes.
void check_emission_range(const Prepared& m, const VectorXd& xmax, const char* function);

// Log-likelihoods are numbers or -inf (no admissible path), never NaN.
void check_log_likelihoods(const VectorXd& ll, const char* function);

// The shapes of means and covars, the covariance type and finite values:
// what every function that reads the state Gaussians needs.
void check_gaussian_params(const HmmParams& p, const char* function);

// Shapes, finiteness and the topology of `p` (positive definiteness is
// checked by prepare()).
void check_param_values(const HmmParams& p, const char* function);

// gamma-weighted statistics of one frame, with fixed sizes for the common D.
using AccumulateFn = void (*)(const Prepared&, const double* x, const double* gamma, Stats& s);

// log b_i(x) = log_norm_i - |W_i x - W_i mu_i|^2 / 2 of one frame for the
// states of blocks [block_begin, block_end) (kStateBlock states each) into
// out[i]; W_i is lower triangular (diagonal for diagonal covariances). The
// inner loops run over a block of states; D is a compile-time constant for
// the common sizes. `work` holds kStateBlock doubles.
using EmissionFn = void (*)(const Prepared&, const double* x, Index block_begin, Index block_end,
                            double* work, double* out);

// Per-thread workspace and the kernels on one sequence.
class Worker {
 public:
  // Points the workspace at another model of the same shape (next EM iteration).
  void set_model(const Prepared& m) { m_ = &m; }

  explicit Worker(const Prepared& m);

  // Forward log-likelihood, in O(N) memory.
  double score(const double* x, Index stride, Index T, ForwardAlgorithm algorithm);

  // Forward-backward. Adds the sequence's statistics to `stats` (if given)
  // and writes its posteriors to `gamma_out` (T x N, if given). Returns the
  // log-likelihood; -inf (nothing added) when no path is admissible.
  double estep(const double* x, Index stride, Index T, ForwardAlgorithm algorithm, Stats* stats,
               double* gamma_out);

  // Viterbi path into states (T entries); returns its log-probability.
  double viterbi(const double* x, Index stride, Index T, Index* states);

 private:
  void ensure(Index T);

  // log b_i(x_t) of every state for T frames into out (T x N).
  void emissions(const double* x, Index stride, Index T, double* out);

  // One scaled forward step for frame x: cur = (prev A) .* B / c, returning
  // the scale c (0 when it falls below kMinScale). Only the states with
  // predicted mass (prev A)_j > 0 matter: their emissions are computed, the
  // offset is the largest of their log-densities, and e receives
  // B_j = b_j(x) / e^offset for them and 0 for the others (whose value cannot
  // reach any posterior: every path into them has probability 0).
  double scaled_step(const double* prev, const double* x, double* e, double* cur,
                     double* log_offset);

  // One log-space forward step (e is log b of the frame).
  void log_step(const double* prev, const double* e, double* cur) const;

  double final_log_likelihood(const double* last, bool log_space) const;

  // Forward pass keeping two rows; false when the scaled recursion must be abandoned.
  bool forward_streaming(const double* x, Index stride, Index T, bool log_space, double* ll);

  // Scaled forward storing every alpha in a_ and the scaled emissions B in e_.
  bool forward_scaled(const double* x, Index stride, Index T, double* ll);

  bool visit(const double* x, Index stride, Index t, const double* gamma, Stats* acc,
             double* gamma_out);

  bool backward_scaled(const double* x, Index stride, Index T, Stats* acc, double* gamma_out);

  // Log-space forward storing log alpha in a_; e_ holds log b.
  double forward_log(Index T);

  void backward_log(const double* x, Index stride, Index T, double ll, Stats* acc,
                    double* gamma_out);

  void visit_log(const double* x, Index stride, Index t, const double* gamma, Stats* acc,
                 double* gamma_out);

  const Prepared* m_;
  AccumulateFn acc_;
  EmissionFn emit_;
  std::vector<double> z_;
  std::vector<double> e_, a_, inv_c_, chunk_e_, row_a_, row_b_, beta_, tmp_, gamma_;
  std::vector<uint8_t> back_;
  Eigen::ArrayXd exp_work_;  // N rounded up to kExpPacket; Eigen allocates it aligned
  Stats scratch_;
};

// One Worker per thread.
std::vector<Worker> make_workers(const Prepared& m, int n);

// One E-step over all sequences with the given workers (one per thread);
// fills per-sequence log-likelihoods and, when `blocks` is given, the
// statistics of each fixed block of sequences.
void run_estep(const Prepared& m, const MatrixCRef& X, const Sequences& seq,
               std::vector<Worker>& workers, ForwardAlgorithm algorithm, bool forward_only,
               std::vector<Stats>* blocks, VectorXd& ll);

// Threads for an E-step over n_sequences sequences (at most one per block).
int workers_for(int n_threads, Index n_sequences);

}  // namespace hmm_detail
}  // namespace rpdhmm
