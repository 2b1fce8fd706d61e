// Private to the library: the kernels of the left-to-right HMM (rpdhmm/hmm.hpp)
// that the scoring API (hmm.cpp) and Baum-Welch (hmm_em.cpp) share: the
// sequences of a call, the model made ready for the kernels, the per-thread
// workspace with the forward-backward and Viterbi recursions on one sequence,
// and the E-step over all sequences. Defined in hmm_kernels.cpp.
#pragma once

#include <algorithm>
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
// A state's unnormalised scaled forward value (prev A)_j B_j below this may
// have lost precision (underflow of B_j or of the product): the node is
// weak, and the backward pass bounds what the paths through it could carry
// (see Worker::backward_scaled).
constexpr double kWeakValue = 1e-280;
// The scaled result stands when the weak nodes could carry at most this
// share of the likelihood (about that many nats), else log space is used.
constexpr double kMaxWeakShare = 1e-14;
// A score keeps the rows of its scaled forward pass for the weak-node check
// (two arrays of T (Np + 4) doubles); a longer sequence is scored in log
// space, in O(N) memory (past a few thousand frames its scaled pass nearly
// always has weak nodes, the states its paths left behind).
constexpr Index kMaxScoreRowEntries = Index{1} << 22;
// Posteriors of a frame must sum to one within this, or log space is used.
constexpr double kPosteriorSumTolerance = 1e-8;
// A state with less total occupancy keeps its mean and covariance.
constexpr double kMinOccupancy = 1e-10;
// Frame posteriors at or below this are left out of the M-step sums (their
// contribution is below the rounding of the sums).
constexpr double kNegligiblePosterior = 1e-15;
// Frames per tile of the emission kernel (a multiple of kLanes): the tile's
// features and log-densities stay in the L1 cache between the kernel that
// writes them and the recursion that reads them.
constexpr Index kTile = 64;
// Frames per SIMD packet of the frame-vectorised kernels: Eigen's packet of
// doubles up to 4 (4 with AVX and with AVX-512, whose 256-bit packets ran
// faster than its 512-bit ones where this was measured; 2 with SSE2).
constexpr Index kLanes = std::min<Index>(4, Eigen::internal::packet_traits<double>::size);
// Packets of frames the emission kernel computes at once (then one at a
// time for the rest of a tile).
constexpr int kGroup = 4;
static_assert(kTile % (kGroup * kLanes) == 0, "a tile holds whole groups of packets");
// States per packet of the scaled forward-backward recursions.
constexpr Index kStatePacket = 4;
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

// The same checks for sequences held apart (at least one; each (T, D), T at
// least the shortest admissible and 1, finite).
void check_model_sequence_list(const HmmParams& p, const std::vector<SequenceView>& sequences,
                               const char* function);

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
  // W_i(k, l), l <= k, packed by rows: tri[i*P + k*(k+1)/2 + l] with
  // P = D(D+1)/2 (only the diagonal is nonzero for diagonal covariances),
  // and (W_i mu_i)(k) at bias[i*D + k].
  std::vector<double> tri, bias;
  VectorXd log_norm;                        // -0.5 (D log 2 pi + log det Sigma_i)
  std::vector<double> stay, next, skip;     // size N + 2, zero padded
  // The scaled recursions run over packets of kStatePacket states: Np is N
  // rounded up to it. Forward: cur_j = prev_j fstay_j + prev_{j-1} fnext_j +
  // prev_{j-2} fskip_j (fnext_j = a(j-1, next), fskip_j = a(j-2, skip));
  // backward: stay, next, skip padded to Np + kStatePacket. Zero beyond N.
  Index Np = 0;
  // States a path can advance per frame: 2 with a nonzero skip, 1 with a
  // nonzero next, else 0. The states a path can occupy at frame t are
  // [0, reachable(t)], whatever the values of the recursion.
  Index reach = 0;
  Index reachable(Index t) const { return std::min(N - 1, t * reach); }
  std::vector<double> fstay, fnext, fskip, bstay, bnext, bskip;
  std::vector<double> lstay, lnext, lskip;  // their logs
  // The logs by packet for the log-space recursions on packets of states
  // (Worker::forward_log_packets), 3 Np each, -inf where no transition is:
  // into state j (stay, from j - 1, from j - 2) and out of state i (stay, to
  // i + 1, to i + 2).
  std::vector<double> log_into, log_out;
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

// The statistics of state i from the frames [begin, end) (multiples of
// kLanes) of one sequence: features xs stored by dimension (xs[d*xstride + t])
// and the state's posteriors g[t] (zero where negligible). Adds sum g, sum g d
// and the weighted scatter sum g d d^T (d = x_t - mu_i; its lower triangle,
// mirrored) to s: a Gram matrix D^T diag(g) D over the frames, one packet of
// kLanes frames at a time. D is a compile-time constant for the common sizes.
using AccumulateFn = void (*)(const Prepared&, Index i, const double* xs, Index xstride,
                              const double* g, Index begin, Index end, Stats& s);

// log b_i(x_t) = log_norm_i - |W_i x_t - W_i mu_i|^2 / 2 of every state i for
// the frames [0, n) (n a multiple of kLanes) of xs (stored by dimension,
// xs[d*xstride + t]) into out[i*ostride + t]; W_i is lower triangular
// (diagonal for diagonal covariances). The inner loops run over a packet of
// frames; D is a compile-time constant for the common sizes.
using EmissionFn = void (*)(const Prepared&, const double* xs, Index xstride, Index n,
                            double* out, Index ostride);

// The same for the one packet of frames [t, t + kLanes): the pipelined
// forward recursion computes the next tile's log-densities a packet at a time
// between its steps.
using EmissionPacketFn = void (*)(const Prepared&, const double* xs, Index xstride, Index t,
                                  double* out, Index ostride);

// States per packet of the pipelined scaled recursions (Worker::forward_pipelined).
#if defined(__AVX2__) && defined(__FMA__)
constexpr Index kMaxPipelinedPackets = 5;  // N <= 20: the rows stay in registers
#else
constexpr Index kMaxPipelinedPackets = 0;  // no pipelined recursions
#endif
// The pipelined forward pass computes the emissions of packet P of frames
// before the step of frame kLanes (P - kPipelineLead), in a ring of
// kPipelineRing > kPipelineLead packets.
constexpr Index kPipelineLead = 2;
constexpr Index kPipelineRing = 4;

// Per-thread workspace and the kernels on one sequence.
class Worker {
 public:
  // Points the workspace at another model of the same shape (next EM iteration).
  void set_model(const Prepared& m) { m_ = &m; }

  explicit Worker(const Prepared& m);

  // Forward log-likelihood: the scaled forward pass checked by a backward
  // pass (O(T N) memory), or log space (O(N) memory) when that check fails,
  // the sequence is longer than kMaxScoreRowEntries allows, or `algorithm`
  // asks for it.
  double score(const double* x, Index stride, Index T, ForwardAlgorithm algorithm);

  // Forward-backward. Adds the sequence's statistics to `stats` (if given)
  // and writes its posteriors to `gamma_out` (T x N, if given). Returns the
  // log-likelihood; -inf (nothing added) when no path is admissible.
  double estep(const double* x, Index stride, Index T, ForwardAlgorithm algorithm, Stats* stats,
               double* gamma_out);

  // Viterbi path into states (T entries); returns its log-probability.
  double viterbi(const double* x, Index stride, Index T, Index* states);

  // How the last estep or score computed its result.
  Recursion recursion() const { return recursion_; }

 private:
  // Sizes the buffers for a sequence of T frames (tp_: T rounded up to
  // kTile): the rows of the scaled recursions and, with `posteriors`, those
  // of the M-step sums.
  void ensure(Index T, bool posteriors);

  // log b of the c <= kTile frames of x into lt_ (state j, frame k at lt_[j*kTile + k]).
  void emission_tile(const double* x, Index stride, Index c);

  // log b_i(x_t) of every state for the T frames of xs_ into out: frame t's
  // row at out + t * stride, zero from N to `width` (T x N: stride = width = N).
  void log_densities(Index T, double* out, Index stride, Index width);

  // The largest log-density of each of the tile's n frames (mt_), the first
  // state that has it (at_) and et_ = exp(lt_ - mt_), vectorised over frames.
  void scale_tile(Index n);

  // One scaled forward step for frame k of the tile: cur = (prev A) .* B / c,
  // returning the scale c (0 when it falls below kMinScale). The states
  // [0, hi] are those a path can occupy (Prepared::reachable): the offset is
  // the largest of their log-densities, and e receives B_j = b_j(x) /
  // e^offset for them and 0 for the others (no path reaches them). The
  // tile's et_ gives B when the frame's best state is among them, a
  // per-frame exp the rest.
  double scaled_step(const double* prev, Index k, Index hi, double* e, double* cur,
                     double* log_offset);

  // The scaled forward and backward recursions with the rows of alpha and
  // beta kept in registers (NP packets of kStatePacket states, N <= NP
  // kStatePacket), where scaled_step and backward_scaled go through memory
  // (a step's loads of the previous row shifted by one and two states wait
  // for its stores). The forward pass computes the log-densities and scaled
  // emissions kPipelineLead packets of frames ahead between its steps, work
  // that does not wait for the recursion. Every alpha goes to a_, B / c'
  // to e_ (features in xs_), 1 / c' to inv_c_. Skip: the model has skips
  // (else their terms, all zero, are left out). The weak nodes and their
  // bound are those of scaled_step and backward_scaled.
  template <int NP, bool Skip>
  bool forward_pipelined(Index T, double* ll);
  template <int NP, bool Skip>
  bool backward_pipelined(Index T, bool acc, double* gamma_out);

  // scale_tile for one packet of frames, log-densities at lt (state j's at
  // lt[j*ls]): mt[0..kLanes), at[0..kLanes) and the scaled emissions by frame
  // into eb (frame f at eb[f*Np], zero from N to Np).
  void scale_packet(const double* lt, Index ls, double* eb, double* mt, double* at);

  // The scaled emissions of scaled_step when the frame's best state lies
  // beyond the states [0, hi] a path can occupy: state j's log-density at
  // lt[j*ls]; e receives Np entries, zero beyond hi; returns the offset.
  double offset_emissions(const double* lt, Index ls, Index hi, double* e);

  // Packets of states of the pipelined recursions for this model (0: none).
  int pipelined_packets() const;

  // f(np, skip), np a std::integral_constant<int, pipelined_packets()> (which
  // must be positive) and skip a std::bool_constant, true when the model has
  // skips: a packet recursion instantiated for this model.
  template <class F>
  decltype(auto) with_packets(F&& f) const;

  // One log-space forward step (state j's log b at e[j * es]).
  void log_step(const double* prev, const double* e, Index es, double* cur) const;

  double final_log_likelihood(const double* last, bool log_space) const;

  // Log-space forward pass keeping two rows, each less its maximum.
  double forward_log_streaming(const double* x, Index stride, Index T);

  // Scaled forward over the sequence in xs_, storing every alpha in a_ and
  // the scaled emissions B in e_.
  bool forward_scaled(Index T, double* ll);

  // Checks frame t's posteriors (they sum to one), keeps them for the M-step
  // sums (acc) and copies them to gamma_out (if given).
  bool visit(Index t, const double* gamma, bool acc, double* gamma_out);

  // The scaled backward pass: posteriors (visit) and, with acc, the expected
  // transition counts. False when the scaled result cannot stand: a frame's
  // posteriors do not sum to one, or the weak nodes of the forward pass (a
  // value below kWeakValue before normalisation) could carry more than
  // kMaxWeakShare of the likelihood.
  bool backward_scaled(Index T, bool acc, double* gamma_out);

  // backward_scaled's bound alone (the share the weak nodes could carry),
  // for a forward pass without posteriors.
  double weak_share(Index T);
  void add_weak(Index t, const double* a, const double* beta,
                Eigen::Array<double, kStatePacket, 1>& weak) const;

  // Log-space forward storing log alpha in a_ (each frame's row normalised,
  // its log normaliser in log_scale_); e_ holds log b. Returns the
  // log-likelihood and the last row's final term in *last.
  double forward_log(Index T, double* last);

  void backward_log(Index T, double z, bool acc, double* gamma_out);

  // forward_log and backward_log on packets of states (NP packets, N <= NP
  // kStatePacket; the builds with the pipelined recursions) with the rows of
  // log alpha and log b in arow and erow: the same recursions, each state's
  // terms in the same order, with exp and log vectorised (within a few ulp
  // of libm's). The expected transitions are the posterior times each way's
  // share of beta (three exponentials fewer per state than exp(log alpha +
  // way - z)). log_space_packets computes the log-densities into erow and
  // runs both; false when the model has no such packets (then forward_log
  // and backward_log). forward_log_streaming_packets: forward_log_streaming's
  // recursion on packets.
  bool log_space_packets(Index T, bool acc, double* gamma_out, double* ll);
  // Skip: the model has skips (else their terms, all -inf, are left out).
  template <int NP, bool Skip>
  double log_space_run(Index T, bool acc, double* gamma_out);
  template <int NP, bool Skip>
  double forward_log_packets(Index T, double* last);
  template <int NP, bool Skip>
  void backward_log_packets(Index T, double z, bool acc, double* gamma_out);
  template <int NP, bool Skip>
  double forward_log_streaming_packets(const double* x, Index stride, Index T);

  void visit_log(Index t, double* gamma, bool acc, double* gamma_out);

  // Posteriors kept for the M-step: keep() writes frame t's into gf_
  // (frame-major, zero where negligible); finish_posteriors() finds each
  // state's span of frames with kept ones (rounded out to packets of frames)
  // and copies them by state into g_ (g_[j*tp_ + t]).
  struct Span {
    Index begin, end;
  };
  void keep(Index t, const double* gamma);
  void finish_posteriors(Index T);

  // The sequence's M-step sums (xs_, the kept posteriors, trans_: expected
  // stay, next and skip counts, Np each) added to stats.
  void accumulate(Index T, Stats& stats);

  // Rows of the scaled recursion: alpha and B of frame t, Np entries after
  // kRowPad zeros (the forward step reads prev[-2] and prev[-1]). The
  // log-space recursions on packets use these rows; the other log-space path
  // uses the same buffers as T x N.
  static constexpr Index kRowPad = kStatePacket;
  double* arow(Index t) { return a_.data() + t * (m_->Np + kRowPad) + kRowPad; }
  double* erow(Index t) { return e_.data() + t * (m_->Np + kRowPad) + kRowPad; }

  const Prepared* m_;
  AccumulateFn acc_;
  EmissionFn emit_;
  EmissionPacketFn emit_packet_;
  Index tp_ = 0;
  std::vector<double> e_, a_, inv_c_, log_scale_, row_a_, row_b_, beta_, tmp_, gamma_, trans_;
  std::vector<double> xs_;  // the sequence by feature: xs_[d*tp_ + t], zero padded
  std::vector<double> g_;   // posteriors by state: g_[j*tp_ + t]
  std::vector<double> gf_;  // posteriors by frame: gf_[t*Np + j]
  std::vector<double> xt_;  // one tile of frames by feature: xt_[d*kTile + k]
  std::vector<double> lt_;  // one tile of log-densities: lt_[j*kTile + k]
  std::vector<double> et_;  // exp(lt_ - mt_), same layout
  std::vector<double> mt_, at_;  // per frame of the tile: largest log-density, its state
  // A ring of kPipelineRing packets of frames for forward_pipelined:
  // log-densities, scaled emissions by frame, mt_, at_.
  std::vector<double> lt2_, eb2_, mt2_, at2_;
  // 1 / the sum of the last alpha (1 for forward_scaled's own recursion,
  // whose rows are normalised; forward_pipelined's sum to their scale).
  double last_inv_sum_ = 1.0;
  // e_ holds B / c' (forward_pipelined) rather than B (scaled_step).
  bool erow_scaled_ = false;
  std::vector<Span> span_;
  bool spans_ready_ = false;     // g_ and span_ hold the sequence's kept posteriors
  std::vector<uint8_t> back_;
  Eigen::Array<double, kStatePacket, 1> lane_;  // 0, 1, ..., kStatePacket - 1
  Recursion recursion_ = Recursion::kScaled;
  bool step_weak_ = false;  // the last scaled_step met a weak node
  Index first_weak_ = 0;    // forward_scaled's first frame with a weak node (T: none)
  Eigen::ArrayXd exp_work_;  // N rounded up to kExpPacket; Eigen allocates it aligned
};

// One Worker per thread.
std::vector<Worker> make_workers(const Prepared& m, int n);

// One E-step over all sequences with the given workers (one per thread);
// fills per-sequence log-likelihoods and, when `blocks` is given, the
// statistics of each fixed block of sequences; `recursions` (if given)
// receives how each sequence was computed.
void run_estep(const Prepared& m, const MatrixCRef& X, const Sequences& seq,
               std::vector<Worker>& workers, ForwardAlgorithm algorithm, bool forward_only,
               std::vector<Stats>* blocks, VectorXd& ll,
               std::vector<Recursion>* recursions = nullptr);

// Threads for an E-step over n_sequences sequences (at most one per block).
int workers_for(int n_threads, Index n_sequences);

}  // namespace hmm_detail
}  // namespace rpdhmm
