#include "rpdhmm/hmm.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <exception>
#include <limits>
#include <mutex>
#include <thread>

#include "rpdhmm/check.hpp"
#include "spd.hpp"

namespace rpdhmm {
namespace {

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

const char* topology_name(bool allow_skip) { return allow_skip ? "with skips" : "without skips"; }

int resolve_threads(int n_threads, Index n_tasks) {
  Index n = n_threads > 0 ? n_threads
                          : static_cast<Index>(std::max(1u, std::thread::hardware_concurrency()));
  return static_cast<int>(std::max<Index>(1, std::min(n, n_tasks)));
}

// body(task, worker) for every task in [0, n_tasks) on n_workers threads; the
// caller is worker 0. The first exception is rethrown after all threads end.
template <class Body>
void parallel_for(Index n_tasks, int n_workers, const Body& body) {
  if (n_workers <= 1) {
    for (Index i = 0; i < n_tasks; ++i) body(i, 0);
    return;
  }
  std::atomic<Index> next{0};
  std::exception_ptr error;
  std::mutex error_mutex;
  auto work = [&](int worker) {
    for (;;) {
      const Index i = next.fetch_add(1);
      if (i >= n_tasks) return;
      try {
        body(i, worker);
      } catch (...) {
        std::lock_guard<std::mutex> lock(error_mutex);
        if (!error) error = std::current_exception();
        next = n_tasks;
        return;
      }
    }
  };
  std::vector<std::thread> threads;
  threads.reserve(static_cast<size_t>(n_workers - 1));
  for (int w = 1; w < n_workers; ++w) threads.emplace_back(work, w);
  work(0);
  for (auto& t : threads) t.join();
  if (error) std::rethrow_exception(error);
}

inline double log_sum_exp3(double a, double b, double c) {
  const double m = std::max(a, std::max(b, c));
  if (m == kNegInf) return kNegInf;
  return m + std::log(std::exp(a - m) + std::exp(b - m) + std::exp(c - m));
}

inline double safe_log(double p) { return p > 0.0 ? std::log(p) : kNegInf; }

// Sum of per-frame log offsets and log scale factors, taking one logarithm
// per ~1e50 of accumulated scale instead of one per frame. Scales lie in
// [kMinScale, 1], so the running product never leaves the normal range.
class LogScaleSum {
 public:
  void add(double log_offset, double scale) {
    offsets_ += log_offset;
    product_ *= scale;
    if (product_ < 1e-50) {
      logs_ += std::log(product_);
      product_ = 1.0;
    }
  }
  double value() const { return offsets_ + (logs_ + std::log(product_)); }

 private:
  double offsets_ = 0.0, logs_ = 0.0, product_ = 1.0;
};

// The sequences of X: offsets[l] is the first row of sequence l.
struct Sequences {
  std::vector<Index> offsets;
  Index max_length = 0;
  Index count() const { return static_cast<Index>(offsets.size()) - 1; }
  Index length(Index l) const { return offsets[l + 1] - offsets[l]; }
};

Sequences check_sequences(const MatrixCRef& X, const IndexVectorCRef& lengths, Index dim,
                          Index min_length, const char* function, const char* why) {
  RPDHMM_CHECK_ARG(X.cols() == dim, function, "X",
                   "a (T, D) array of feature frames with D = " << dim,
                   "shape " << detail::shape_str(X.rows(), X.cols()));
  RPDHMM_CHECK_ARG(lengths.size() >= 1, function, "lengths", "at least one sequence length",
                   "an empty array");
  Sequences s;
  s.offsets.resize(static_cast<size_t>(lengths.size()) + 1, 0);
  Index total = 0;
  for (Index l = 0; l < lengths.size(); ++l) {
    const Index T = lengths[l];
    RPDHMM_CHECK_ARG(T >= 1, function, "lengths", "positive lengths",
                     "length " << T << " for sequence " << l);
    RPDHMM_CHECK_ARG(T >= min_length, function, "lengths",
                     "sequences of at least " << min_length << " frames (" << why << ")",
                     T << " frames in sequence " << l);
    // Checked before adding: a sum that overflowed could wrap around to len(X).
    RPDHMM_CHECK_ARG(T <= X.rows() - total, function, "lengths",
                     "lengths that sum to len(X) = " << X.rows(),
                     "sequence " << l << " of " << T << " frames starting at frame " << total);
    total += T;
    s.offsets[static_cast<size_t>(l) + 1] = total;
    s.max_length = std::max(s.max_length, T);
  }
  RPDHMM_CHECK_ARG(total == X.rows(), function, "lengths",
                   "lengths that sum to len(X) = " << X.rows(), "a sum of " << total);
  RPDHMM_CHECK_FINITE(X, function, "X");
  return s;
}

std::string min_length_reason(const HmmParams& p) {
  std::ostringstream s;
  s << "a path through all " << p.n_states() << " states " << topology_name(p.allow_skip)
    << " must end in the last state";
  return s.str();
}

Sequences check_model_sequences(const HmmParams& p, const MatrixCRef& X,
                                const IndexVectorCRef& lengths, const char* function) {
  const Index min_len = min_sequence_length(p.n_states(), p.allow_skip, p.end_in_last_state);
  return check_sequences(X, lengths, p.dim(), min_len, function, min_length_reason(p).c_str());
}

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

Prepared prepare(const HmmParams& p, const char* function) {
  Prepared m;
  m.N = p.n_states();
  m.D = p.dim();
  m.full = p.covariance_type == CovarianceType::kFull;
  m.end = p.end_in_last_state;
  m.means = p.means;
  const Index N = m.N, D = m.D;
  const Index Np = (N + kStateBlock - 1) / kStateBlock * kStateBlock;
  m.padded_states = Np;
  m.wt.assign(static_cast<size_t>(D * D * Np), 0.0);
  m.bias.assign(static_cast<size_t>(D * Np), 0.0);
  m.log_norm_padded.assign(static_cast<size_t>(Np), 0.0);
  m.log_norm.resize(N);
  Eigen::LLT<Eigen::MatrixXd> llt(D);
  for (Index i = 0; i < N; ++i) {
    Eigen::MatrixXd w;
    double log_det = 0.0;
    if (m.full) {
      const auto S = p.covars.middleRows(i * D, D);
      llt.compute(S);
      const bool ok = detail::positive_definite(llt, S);
      if (ok) log_det = 2.0 * llt.matrixLLT().diagonal().array().log().sum();
      RPDHMM_CHECK_ARG(
          ok, function, "covars", "symmetric positive definite covariances",
          "a covariance that is not positive definite for state "
              << i
              << (function == std::string("fit_em") ? " after an M-step (raise covar_floor)" : ""));
      w = llt.matrixL().solve(Eigen::MatrixXd::Identity(D, D));
    } else {
      const Eigen::RowVectorXd var = p.covars.row(i);
      RPDHMM_CHECK_ARG(
          (var.array() > 0.0).all() && var.allFinite(), function, "covars",
          "finite positive variances",
          "a variance <= 0 or not finite for state "
              << i
              << (function == std::string("fit_em") ? " after an M-step (raise covar_floor)" : ""));
      w = var.array().rsqrt().matrix().asDiagonal();
      log_det = var.array().log().sum();
    }
    const Eigen::VectorXd wmu = w * p.means.row(i).transpose();
    RPDHMM_CHECK_ARG(w.allFinite() && wmu.allFinite(), function, "covars",
                     "covariances whose whitening Sigma^-1/2 of the means stays within the range "
                     "of a double (about 1e308)",
                     "state " << i << ", whose whitened mean overflows");
    for (Index k = 0; k < D; ++k) {
      const Index blk = i / kStateBlock, u = i % kStateBlock;
      m.bias[(blk * D + k) * kStateBlock + u] = wmu[k];
      for (Index l = 0; l <= k; ++l) m.wt[((blk * D + k) * D + l) * kStateBlock + u] = w(k, l);
    }
    m.log_norm[i] = -0.5 * (static_cast<double>(D) * kLog2Pi + log_det);
    m.log_norm_padded[i] = m.log_norm[i];
  }
  const size_t n = static_cast<size_t>(N) + 2;
  m.stay.assign(n, 0.0);
  m.next.assign(n, 0.0);
  m.skip.assign(n, 0.0);
  for (Index i = 0; i < N; ++i) {
    m.stay[i] = p.transitions(i, 0);
    m.next[i] = p.transitions(i, 1);
    m.skip[i] = p.transitions(i, 2);
  }
  m.lstay.resize(n);
  m.lnext.resize(n);
  m.lskip.resize(n);
  for (size_t i = 0; i < n; ++i) {
    m.lstay[i] = safe_log(m.stay[i]);
    m.lnext[i] = safe_log(m.next[i]);
    m.lskip[i] = safe_log(m.skip[i]);
  }
  return m;
}

// Largest |x_d| of every feature d of X (finite, at least one frame).
VectorXd feature_magnitudes(const MatrixCRef& X) {
  return X.cwiseAbs().colwise().maxCoeff().transpose();
}

// The emission kernel computes z = W_i x - W_i mu_i term by term; refuse
// frames for which a partial sum could overflow (it would then meet inf -
// inf): |W_i mu_i|_k + sum_l |W_i(k, l)| max|x_l| must stay below half the
// double range. O(N D^2), once per call; `xmax` from feature_magnitudes.
void check_emission_range(const Prepared& m, const VectorXd& xmax, const char* function) {
  constexpr double kLimit = 0.5 * std::numeric_limits<double>::max();
  constexpr Index B = kStateBlock;
  const Index D = m.D;
  for (Index i = 0; i < m.N; ++i) {
    const Index blk = i / B, u = i % B;
    for (Index k = 0; k < D; ++k) {
      double bound = std::abs(m.bias[(blk * D + k) * B + u]);
      for (Index l = m.full ? 0 : k; l <= k; ++l)
        bound += std::abs(m.wt[((blk * D + k) * D + l) * B + u]) * xmax[l];
      RPDHMM_CHECK_ARG(bound < kLimit, function, "X",
                       "frames the model can score: the whitened deviations Sigma_i^-1/2 (x - "
                       "mu_i) within the range of a double (about 1e308)",
                       "frames of magnitude up to " << xmax.maxCoeff() << ", too large for state "
                                                    << i);
    }
  }
}

// Log-likelihoods are numbers or -inf (no admissible path), never NaN.
void check_log_likelihoods(const VectorXd& ll, const char* function) {
  for (Index l = 0; l < ll.size(); ++l)
    RPDHMM_CHECK_ARG(!std::isnan(ll[l]), function, "X",
                     "frames whose log-densities stay within the range of a double",
                     "a NaN log-likelihood for sequence " << l);
}

// gamma-weighted statistics of one frame, with fixed sizes for the common D.
using AccumulateFn = void (*)(const Prepared&, const double* x, const double* gamma, Stats& s);

template <int DS>
void accumulate_frame(const Prepared& m, const double* x, const double* gamma, Stats& s) {
  using Vec = Eigen::Matrix<double, DS, 1>;
  using Mat = Eigen::Matrix<double, DS, DS, Eigen::RowMajor>;
  const Index D = m.D;
  const Eigen::Map<const Vec> xv(x, D);
  Vec d(D), wd(D);
  for (Index i = 0; i < m.N; ++i) {
    const double w = gamma[i];
    if (w <= kNegligiblePosterior) continue;
    d = xv - Eigen::Map<const Vec>(m.means.data() + i * D, D);
    wd = w * d;
    s.occupancy[i] += w;
    Eigen::Map<Vec>(s.first.data() + i * D, D) += wd;
    if (m.full) {
      Eigen::Map<Mat>(s.second.data() + i * D * D, D, D).noalias() += wd * d.transpose();
    } else {
      Eigen::Map<Vec>(s.second.data() + i * D, D) += wd.cwiseProduct(d);
    }
  }
}

AccumulateFn accumulate_for(Index D) {
  switch (D) {
    case 3:
      return &accumulate_frame<3>;
    case 6:
      return &accumulate_frame<6>;
    case 9:
      return &accumulate_frame<9>;
    default:
      return &accumulate_frame<Eigen::Dynamic>;
  }
}

// log b_i(x) = log_norm_i - |W_i x - W_i mu_i|^2 / 2 of one frame for the
// states of blocks [block_begin, block_end) (kStateBlock states each) into
// out[i]; W_i is lower triangular (diagonal for diagonal covariances). The
// inner loops run over a block of states; D is a compile-time constant for
// the common sizes. `work` holds kStateBlock doubles.
using EmissionFn = void (*)(const Prepared&, const double* x, Index block_begin, Index block_end,
                            double* work, double* out);

template <int DS, bool Full>
void emissions_frame(const Prepared& m, const double* x, Index block_begin, Index block_end,
                     double* work, double* out) {
  using Block = Eigen::Array<double, kStateBlock, 1>;
  using CMap = Eigen::Map<const Block>;
  constexpr Index B = kStateBlock;
  const Index D = DS > 0 ? DS : m.D, N = m.N;
  for (Index blk = block_begin; blk < block_end; ++blk) {
    const double* w = m.wt.data() + blk * D * D * B;
    const double* bias = m.bias.data() + blk * D * B;
    Block q = Block::Zero();
    for (Index k = 0; k < D; ++k) {
      Block z = -CMap(bias + k * B);
      for (Index l = Full ? 0 : k; l <= k; ++l) z += CMap(w + (k * D + l) * B) * x[l];
      q += z.square();
    }
    const Index i = blk * B;
    double* o = i + B <= N ? out + i : work;
    Eigen::Map<Block> ob(o);
    ob = CMap(m.log_norm_padded.data() + i) - 0.5 * q;
    if (o == work)
      for (Index u = 0; i + u < N; ++u) out[i + u] = work[u];
  }
}

template <bool Full>
EmissionFn emissions_for_dim(Index D) {
  switch (D) {
    case 3:
      return &emissions_frame<3, Full>;
    case 6:
      return &emissions_frame<6, Full>;
    case 9:
      return &emissions_frame<9, Full>;
    default:
      return &emissions_frame<0, Full>;
  }
}

EmissionFn emissions_for(const Prepared& m) {
  return m.full ? emissions_for_dim<true>(m.D) : emissions_for_dim<false>(m.D);
}

// Per-thread workspace and the kernels on one sequence.
class Worker {
 public:
  // Points the workspace at another model of the same shape (next EM iteration).
  void set_model(const Prepared& m) { m_ = &m; }

  explicit Worker(const Prepared& m) : m_(&m), acc_(accumulate_for(m.D)) {
    z_.assign(static_cast<size_t>(m.padded_states), 0.0);
    emit_ = emissions_for(m);
    beta_.assign(static_cast<size_t>(m.N) + 2, 0.0);
    tmp_.assign(static_cast<size_t>(m.N) + 2, 0.0);
    gamma_.assign(static_cast<size_t>(m.N), 0.0);
    exp_work_.setZero((m.N + kExpPacket - 1) / kExpPacket * kExpPacket);
    scratch_.reset(m.N, m.D, m.full);
  }

  // Forward log-likelihood, in O(N) memory.
  double score(const double* x, Index stride, Index T, ForwardAlgorithm algorithm) {
    if (algorithm == ForwardAlgorithm::kScaled) {
      double ll = 0.0;
      if (forward_streaming(x, stride, T, /*log_space=*/false, &ll)) return ll;
    }
    double ll = 0.0;
    forward_streaming(x, stride, T, /*log_space=*/true, &ll);
    return ll;
  }

  // Forward-backward. Adds the sequence's statistics to `stats` (if given)
  // and writes its posteriors to `gamma_out` (T x N, if given). Returns the
  // log-likelihood; -inf (nothing added) when no path is admissible.
  double estep(const double* x, Index stride, Index T, ForwardAlgorithm algorithm, Stats* stats,
               double* gamma_out) {
    const Index N = m_->N;
    ensure(T);
    Stats* acc = stats ? &scratch_ : nullptr;
    if (algorithm == ForwardAlgorithm::kScaled) {
      double ll = 0.0;
      if (forward_scaled(x, stride, T, &ll)) {
        if (acc) acc->reset(N, m_->D, m_->full);
        if (backward_scaled(x, stride, T, acc, gamma_out)) {
          if (stats) stats->add(scratch_);
          return ll;
        }
      }
    }
    emissions(x, stride, T, e_.data());
    const double ll = forward_log(T);
    if (ll == kNegInf) return ll;
    if (acc) acc->reset(N, m_->D, m_->full);
    backward_log(x, stride, T, ll, acc, gamma_out);
    if (stats) stats->add(scratch_);
    return ll;
  }

  // Viterbi path into states (T entries); returns its log-probability.
  double viterbi(const double* x, Index stride, Index T, Index* states) {
    const Index N = m_->N;
    back_.resize(static_cast<size_t>(T * N));
    chunk_e_.resize(static_cast<size_t>(kChunk * N));
    std::vector<double> delta(static_cast<size_t>(N) + 2, kNegInf), prev(delta);
    for (Index t0 = 0; t0 < T; t0 += kChunk) {
      const Index c = std::min(kChunk, T - t0);
      emissions(x + t0 * stride, stride, c, chunk_e_.data());
      for (Index k = 0; k < c; ++k) {
        const Index t = t0 + k;
        const double* e = chunk_e_.data() + k * N;
        uint8_t* bp = back_.data() + t * N;
        if (t == 0) {
          std::fill(delta.begin(), delta.end(), kNegInf);
          delta[0] = e[0];
          std::fill(bp, bp + N, uint8_t{0});
          continue;
        }
        std::swap(delta, prev);
        for (Index j = 0; j < N; ++j) {
          double best = prev[j] + m_->lstay[j];
          uint8_t arg = 0;
          if (j >= 1) {
            const double v = prev[j - 1] + m_->lnext[j - 1];
            if (v > best) best = v, arg = 1;
          }
          if (j >= 2) {
            const double v = prev[j - 2] + m_->lskip[j - 2];
            if (v > best) best = v, arg = 2;
          }
          delta[j] = best + e[j];
          bp[j] = arg;
        }
      }
    }
    Index last = N - 1;
    if (!m_->end) {
      for (Index j = 0; j < N; ++j)
        if (delta[j] > delta[last]) last = j;
    }
    const double ll = delta[last];
    if (ll == kNegInf) {
      std::fill(states, states + T, Index{-1});
      return ll;
    }
    for (Index t = T - 1; t >= 0; --t) {
      states[t] = last;
      last -= back_[t * N + last];
    }
    return ll;
  }

 private:
  void ensure(Index T) {
    const size_t need = static_cast<size_t>(T * m_->N);
    if (e_.size() < need) {
      e_.resize(need);
      a_.resize(need);
    }
    if (inv_c_.size() < static_cast<size_t>(T)) inv_c_.resize(static_cast<size_t>(T));
  }

  // log b_i(x_t) of every state for T frames into out (T x N).
  void emissions(const double* x, Index stride, Index T, double* out) {
    const Index blocks = m_->padded_states / kStateBlock;
    for (Index t = 0; t < T; ++t) emit_(*m_, x + t * stride, 0, blocks, z_.data(), out + t * m_->N);
  }

  // One scaled forward step for frame x: cur = (prev A) .* B / c, returning
  // the scale c (0 when it falls below kMinScale). Only the states with
  // predicted mass (prev A)_j > 0 matter: their emissions are computed, the
  // offset is the largest of their log-densities, and e receives
  // B_j = b_j(x) / e^offset for them and 0 for the others (whose value cannot
  // reach any posterior: every path into them has probability 0).
  double scaled_step(const double* prev, const double* x, double* e, double* cur,
                     double* log_offset) {
    const Index N = m_->N;
    const double* st = m_->stay.data();
    const double* nx = m_->next.data();
    const double* sk = m_->skip.data();
    Index lo = 0, hi = 0;
    if (prev == nullptr) {
      cur[0] = 1.0;
      for (Index j = 1; j < N; ++j) cur[j] = 0.0;
    } else {
      cur[0] = prev[0] * st[0];
      if (N > 1) cur[1] = prev[1] * st[1] + prev[0] * nx[0];
      for (Index j = 2; j < N; ++j)
        cur[j] = prev[j] * st[j] + prev[j - 1] * nx[j - 1] + prev[j - 2] * sk[j - 2];
      lo = 0;
      while (lo < N && !(cur[lo] > 0.0)) ++lo;
      if (lo == N) return 0.0;
      hi = N - 1;
      while (!(cur[hi] > 0.0)) --hi;
    }
    emit_(*m_, x, lo / kStateBlock, hi / kStateBlock + 1, z_.data(), e);
    double mx = e[lo];
    for (Index j = lo + 1; j <= hi; ++j) mx = std::max(mx, e[j]);
    *log_offset = mx;
    for (Index j = 0; j < lo; ++j) e[j] = 0.0;
    for (Index j = hi + 1; j < N; ++j) e[j] = 0.0;
    // Eigen's vectorised exp, on a copy at the start of an aligned buffer whose
    // length is a multiple of every packet size: every element then goes
    // through the packet exp. Applied to e + lo in place, Eigen would peel
    // elements up to the first vector-aligned address with the scalar std::exp
    // (which rounds differently), and which elements those are would depend on
    // where the heap put e_, so results would change from run to run with AVX.
    const Index n = hi - lo + 1;
    exp_work_.head(n) = Eigen::Map<const Eigen::ArrayXd>(e + lo, n) - mx;
    exp_work_ = exp_work_.exp();
    std::copy(exp_work_.data(), exp_work_.data() + n, e + lo);
    double c = 0.0;
    for (Index j = lo; j <= hi; ++j) c += (cur[j] *= e[j]);
    if (!(c >= kMinScale) || !std::isfinite(c)) return 0.0;
    const double ic = 1.0 / c;
    for (Index j = lo; j <= hi; ++j) cur[j] *= ic;
    return c;
  }

  // One log-space forward step (e is log b of the frame).
  void log_step(const double* prev, const double* e, double* cur) const {
    const Index N = m_->N;
    if (prev == nullptr) {
      cur[0] = e[0];
      for (Index j = 1; j < N; ++j) cur[j] = kNegInf;
      return;
    }
    for (Index j = 0; j < N; ++j) {
      const double a = prev[j] + m_->lstay[j];
      const double b = j >= 1 ? prev[j - 1] + m_->lnext[j - 1] : kNegInf;
      const double c = j >= 2 ? prev[j - 2] + m_->lskip[j - 2] : kNegInf;
      cur[j] = e[j] + log_sum_exp3(a, b, c);
    }
  }

  double final_log_likelihood(const double* last, bool log_space) const {
    const Index N = m_->N;
    if (log_space) {
      if (m_->end) return last[N - 1];
      double mx = kNegInf;
      for (Index j = 0; j < N; ++j) mx = std::max(mx, last[j]);
      if (mx == kNegInf) return kNegInf;
      double s = 0.0;
      for (Index j = 0; j < N; ++j) s += std::exp(last[j] - mx);
      return mx + std::log(s);
    }
    return m_->end ? safe_log(last[N - 1]) : 0.0;  // the normalised alphas sum to one
  }

  // Forward pass keeping two rows; false when the scaled recursion must be abandoned.
  bool forward_streaming(const double* x, Index stride, Index T, bool log_space, double* ll) {
    const Index N = m_->N;
    chunk_e_.resize(static_cast<size_t>(kChunk * N));
    row_a_.assign(static_cast<size_t>(N), 0.0);
    row_b_.assign(static_cast<size_t>(N), 0.0);
    double* prev = nullptr;
    double* cur = row_a_.data();
    LogScaleSum total;
    for (Index t0 = 0; t0 < T; t0 += kChunk) {
      const Index c = std::min(kChunk, T - t0);
      if (log_space) emissions(x + t0 * stride, stride, c, chunk_e_.data());
      for (Index k = 0; k < c; ++k) {
        double* e = chunk_e_.data() + k * N;
        if (log_space) {
          log_step(prev, e, cur);
        } else {
          double offset = 0.0;
          const double s = scaled_step(prev, x + (t0 + k) * stride, e, cur, &offset);
          if (s == 0.0) return false;
          total.add(offset, s);
        }
        prev = cur;
        cur = (cur == row_a_.data()) ? row_b_.data() : row_a_.data();
      }
    }
    const double fin = final_log_likelihood(prev, log_space);
    if (!log_space) {
      if (m_->end && !(prev[N - 1] >= kMinScale)) return false;
      *ll = total.value() + fin;
    } else {
      *ll = fin;
    }
    return true;
  }

  // Scaled forward storing every alpha in a_ and the scaled emissions B in e_.
  bool forward_scaled(const double* x, Index stride, Index T, double* ll) {
    const Index N = m_->N;
    LogScaleSum total;
    for (Index t = 0; t < T; ++t) {
      double offset = 0.0;
      const double s = scaled_step(t ? a_.data() + (t - 1) * N : nullptr, x + t * stride,
                                   e_.data() + t * N, a_.data() + t * N, &offset);
      if (s == 0.0) return false;
      inv_c_[t] = 1.0 / s;
      total.add(offset, s);
    }
    const double* last = a_.data() + (T - 1) * N;
    if (m_->end && !(last[N - 1] >= kMinScale)) return false;
    *ll = total.value() + final_log_likelihood(last, false);
    return true;
  }

  bool visit(const double* x, Index stride, Index t, const double* gamma, Stats* acc,
             double* gamma_out) {
    const Index N = m_->N;
    double sum = 0.0;
    for (Index j = 0; j < N; ++j) sum += gamma[j];
    if (!(std::abs(sum - 1.0) <= kPosteriorSumTolerance)) return false;
    if (acc) acc_(*m_, x + t * stride, gamma, *acc);
    if (gamma_out) std::copy(gamma, gamma + N, gamma_out + t * N);
    return true;
  }

  bool backward_scaled(const double* x, Index stride, Index T, Stats* acc, double* gamma_out) {
    const Index N = m_->N;
    double* beta = beta_.data();
    double* tmp = tmp_.data();
    double* g = gamma_.data();
    const double* st = m_->stay.data();
    const double* nx = m_->next.data();
    const double* sk = m_->skip.data();
    const double* last = a_.data() + (T - 1) * N;
    for (Index j = 0; j < N; ++j) beta[j] = m_->end ? (j == N - 1 ? 1.0 / last[j] : 0.0) : 1.0;
    for (Index j = 0; j < N; ++j) g[j] = last[j] * beta[j];
    if (!visit(x, stride, T - 1, g, acc, gamma_out)) return false;
    double* trans = acc ? acc->trans.data() : nullptr;
    for (Index t = T - 2; t >= 0; --t) {
      const double* e = e_.data() + (t + 1) * N;
      const double ic = inv_c_[t + 1];
      for (Index j = 0; j < N; ++j) tmp[j] = e[j] * beta[j] * ic;
      const double* a = a_.data() + t * N;
      for (Index i = 0; i < N; ++i) {
        const double bs = st[i] * tmp[i];
        const double bn = nx[i] * tmp[i + 1];
        const double bk = sk[i] * tmp[i + 2];
        if (trans) {
          trans[3 * i] += a[i] * bs;
          trans[3 * i + 1] += a[i] * bn;
          trans[3 * i + 2] += a[i] * bk;
        }
        beta[i] = bs + bn + bk;
        g[i] = a[i] * beta[i];
      }
      if (!visit(x, stride, t, g, acc, gamma_out)) return false;
    }
    return true;
  }

  // Log-space forward storing log alpha in a_; e_ holds log b.
  double forward_log(Index T) {
    const Index N = m_->N;
    for (Index t = 0; t < T; ++t)
      log_step(t ? a_.data() + (t - 1) * N : nullptr, e_.data() + t * N, a_.data() + t * N);
    return final_log_likelihood(a_.data() + (T - 1) * N, true);
  }

  void backward_log(const double* x, Index stride, Index T, double ll, Stats* acc,
                    double* gamma_out) {
    const Index N = m_->N;
    double* lb = beta_.data();
    double* tmp = tmp_.data();
    double* g = gamma_.data();
    tmp[N] = tmp[N + 1] = kNegInf;
    const double* la = a_.data() + (T - 1) * N;
    for (Index j = 0; j < N; ++j) lb[j] = m_->end ? (j == N - 1 ? 0.0 : kNegInf) : 0.0;
    for (Index j = 0; j < N; ++j) g[j] = std::exp(la[j] + lb[j] - ll);
    visit_log(x, stride, T - 1, g, acc, gamma_out);
    double* trans = acc ? acc->trans.data() : nullptr;
    for (Index t = T - 2; t >= 0; --t) {
      const double* e = e_.data() + (t + 1) * N;
      for (Index j = 0; j < N; ++j) tmp[j] = e[j] + lb[j];
      la = a_.data() + t * N;
      for (Index i = 0; i < N; ++i) {
        const double ts = m_->lstay[i] + tmp[i];
        const double tn = m_->lnext[i] + tmp[i + 1];
        const double tk = m_->lskip[i] + tmp[i + 2];
        if (trans) {
          trans[3 * i] += std::exp(la[i] + ts - ll);
          trans[3 * i + 1] += std::exp(la[i] + tn - ll);
          trans[3 * i + 2] += std::exp(la[i] + tk - ll);
        }
        lb[i] = log_sum_exp3(ts, tn, tk);
        g[i] = std::exp(la[i] + lb[i] - ll);
      }
      visit_log(x, stride, t, g, acc, gamma_out);
    }
  }

  void visit_log(const double* x, Index stride, Index t, const double* gamma, Stats* acc,
                 double* gamma_out) {
    if (acc) acc_(*m_, x + t * stride, gamma, *acc);
    if (gamma_out) std::copy(gamma, gamma + m_->N, gamma_out + t * m_->N);
  }

  const Prepared* m_;
  AccumulateFn acc_;
  EmissionFn emit_;
  std::vector<double> z_;
  std::vector<double> e_, a_, inv_c_, chunk_e_, row_a_, row_b_, beta_, tmp_, gamma_;
  std::vector<uint8_t> back_;
  Eigen::ArrayXd exp_work_;  // N rounded up to kExpPacket; Eigen allocates it aligned
  Stats scratch_;
};

// Fixed partition of the sequences into contiguous blocks (independent of threads).
std::vector<Index> block_bounds(Index n_sequences) {
  const Index n_blocks = std::min(n_sequences, kMaxBlocks);
  std::vector<Index> b(static_cast<size_t>(n_blocks) + 1);
  for (Index k = 0; k <= n_blocks; ++k) b[k] = k * n_sequences / n_blocks;
  return b;
}

std::vector<Worker> make_workers(const Prepared& m, int n) {
  std::vector<Worker> w;
  w.reserve(static_cast<size_t>(n));
  for (int i = 0; i < n; ++i) w.emplace_back(m);
  return w;
}

// One E-step over all sequences with the given workers (one per thread);
// fills per-sequence log-likelihoods and, when `blocks` is given, the
// statistics of each fixed block of sequences.
void run_estep(const Prepared& m, const MatrixCRef& X, const Sequences& seq,
               std::vector<Worker>& workers, ForwardAlgorithm algorithm, bool forward_only,
               std::vector<Stats>* blocks, VectorXd& ll) {
  const Index L = seq.count();
  ll.resize(L);
  const std::vector<Index> bounds = block_bounds(L);
  const Index n_blocks = static_cast<Index>(bounds.size()) - 1;
  for (Worker& w : workers) w.set_model(m);
  if (blocks) {
    blocks->resize(static_cast<size_t>(n_blocks));
    for (auto& b : *blocks) b.reset(m.N, m.D, m.full);
  }
  const Index stride = X.outerStride();
  const int n_workers = static_cast<int>(std::min<Index>(n_blocks, workers.size()));
  parallel_for(n_blocks, n_workers, [&](Index b, int w) {
    for (Index l = bounds[b]; l < bounds[b + 1]; ++l) {
      const double* x = X.data() + seq.offsets[l] * stride;
      const Index T = seq.length(l);
      ll[l] = forward_only ? workers[w].score(x, stride, T, algorithm)
                           : workers[w].estep(x, stride, T, algorithm,
                                              blocks ? &(*blocks)[b] : nullptr, nullptr);
    }
  });
}

int workers_for(int n_threads, Index n_sequences) {
  return resolve_threads(n_threads, std::min(n_sequences, kMaxBlocks));
}

// Shapes, finiteness and the topology of `p` (positive definiteness is
// checked by prepare()).
void check_param_values(const HmmParams& p, const char* function);

void check_em_options(const EmOptions& o) {
  RPDHMM_CHECK_ARG(o.n_iter >= 0, "fit_em", "n_iter", "an integer >= 0", o.n_iter);
  RPDHMM_CHECK_ARG(!std::isnan(o.tol) && o.tol < std::numeric_limits<double>::infinity(), "fit_em",
                   "tol", "a number (or -inf to run all iterations)", o.tol);
  RPDHMM_CHECK_ARG(std::isfinite(o.covar_floor) && o.covar_floor >= 0.0, "fit_em", "covar_floor",
                   "a finite number >= 0", o.covar_floor);
}

void check_gaussian_params(const HmmParams& p, const char* function);

void check_floor_args(const HmmParams& p, const VectorXd& variances, double floor) {
  RPDHMM_CHECK_ARG(variances.size() == p.dim(), "apply_covariance_floor", "variances",
                   p.dim() << " feature variances", variances.size());
  RPDHMM_CHECK_ARG(variances.allFinite() && (variances.array() > 0.0).all(),
                   "apply_covariance_floor", "variances", "finite positive variances",
                   "a value <= 0 or not finite");
  RPDHMM_CHECK_ARG(std::isfinite(floor) && floor >= 0.0, "apply_covariance_floor", "floor",
                   "a finite number >= 0", floor);
}

}  // namespace

Index min_sequence_length(Index n_states, bool allow_skip, bool end_in_last_state) {
  RPDHMM_CHECK_ARG(n_states >= 1, "min_sequence_length", "n_states", "an integer >= 1", n_states);
  if (!end_in_last_state || n_states <= 1) return 1;
  return allow_skip ? 1 + n_states / 2 : n_states;  // 1 + ceil((N-1)/2) = 1 + floor(N/2)
}

namespace {
// The shapes of means and covars, the covariance type and finite values:
// what every function that reads the state Gaussians needs.
void check_gaussian_params(const HmmParams& p, const char* function) {
  const Index N = p.means.rows(), D = p.means.cols();
  RPDHMM_CHECK_ARG(p.covariance_type == CovarianceType::kFull ||
                       p.covariance_type == CovarianceType::kDiagonal,
                   function, "covariance_type", "CovarianceType::kFull or kDiagonal",
                   "the value " << static_cast<int>(p.covariance_type));
  RPDHMM_CHECK_ARG(N >= 1, function, "means", "at least one state (n_states >= 1)",
                   "shape " << detail::shape_str(N, D));
  RPDHMM_CHECK_ARG(D >= 1, function, "means", "an (N, D) array with D >= 1",
                   "shape " << detail::shape_str(N, D));
  RPDHMM_CHECK_FINITE(p.means, function, "means");
  const bool full = p.covariance_type == CovarianceType::kFull;
  if (full) {
    // N * D * D entries (the whitening factors of prepare() too), counted first.
    detail::checked_product(function, "covars", {N, D, D});
    RPDHMM_CHECK_ARG(p.covars.rows() == N * D && p.covars.cols() == D, function, "covars",
                     N << " blocks of " << D << "x" << D,
                     "shape " << detail::shape_str(p.covars.rows(), p.covars.cols()));
  } else {
    RPDHMM_CHECK_ARG(p.covars.rows() == N && p.covars.cols() == D, function, "covars",
                     "an (N, D) array of variances with N = " << N << ", D = " << D,
                     "shape " << detail::shape_str(p.covars.rows(), p.covars.cols()));
  }
  RPDHMM_CHECK_FINITE(p.covars, function, "covars");
}

void check_param_values(const HmmParams& p, const char* function) {
  check_gaussian_params(p, function);
  const Index N = p.means.rows(), D = p.means.cols();
  const bool full = p.covariance_type == CovarianceType::kFull;
  if (full) {
    for (Index i = 0; i < N; ++i) {
      const auto c = p.covars.middleRows(i * D, D);
      const double scale = c.cwiseAbs().maxCoeff();
      const double asym = (c - c.transpose()).cwiseAbs().maxCoeff();
      RPDHMM_CHECK_ARG(asym <= 1e-8 * scale, function, "covars", "symmetric covariances",
                       "an asymmetry of " << asym << " in state " << i);
    }
  }
  RPDHMM_CHECK_ARG(p.transitions.rows() == N && p.transitions.cols() == 3, function, "transitions",
                   "an (N, 3) array [stay, next, skip] with N = " << N,
                   "shape " << detail::shape_str(p.transitions.rows(), p.transitions.cols()));
  RPDHMM_CHECK_FINITE(p.transitions, function, "transitions");
  for (Index i = 0; i < N; ++i) {
    const auto r = p.transitions.row(i);
    RPDHMM_CHECK_ARG((r.array() >= 0.0).all(), function, "transitions",
                     "non-negative probabilities", "a negative entry in row " << i);
    RPDHMM_CHECK_ARG(std::abs(r.sum() - 1.0) <= 1e-6, function, "transitions", "rows that sum to 1",
                     "a sum of " << r.sum() << " in row " << i);
    RPDHMM_CHECK_ARG(i + 1 < N || r(1) == 0.0, function, "transitions",
                     "no transition out of the last state", "a(" << i << ", next) = " << r(1));
    RPDHMM_CHECK_ARG((p.allow_skip && i + 2 < N) || r(2) == 0.0, function, "transitions",
                     "zero skip probabilities "
                         << (p.allow_skip ? "for the last two states" : "(skips not allowed)"),
                     "a(" << i << ", skip) = " << r(2));
  }
}
}  // namespace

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
  const int n_workers = resolve_threads(n_threads, L);
  std::vector<Worker> workers = make_workers(m, n_workers);
  const Index stride = X.outerStride();
  parallel_for(L, n_workers, [&](Index l, int w) {
    const Index T = seq.length(l);
    out.log_likelihoods[l] =
        workers[w].estep(X.data() + seq.offsets[l] * stride, stride, T, algorithm, nullptr,
                         out.posteriors.data() + seq.offsets[l] * m.N);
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

VectorXd feature_variances(const MatrixCRef& X) {
  RPDHMM_CHECK_ARG(X.rows() >= 1 && X.cols() >= 1, "feature_variances", "X",
                   "a (T, D) array with T >= 1 and D >= 1",
                   "shape " << detail::shape_str(X.rows(), X.cols()));
  RPDHMM_CHECK_FINITE(X, "feature_variances", "X");
  const Eigen::RowVectorXd mean = X.colwise().mean();
  VectorXd v = (X.rowwise() - mean).array().square().colwise().mean().transpose();
  const double vmax = v.maxCoeff();
  RPDHMM_CHECK_ARG(vmax > 0.0, "feature_variances", "X", "at least one feature that varies",
                   "every feature constant over all " << X.rows() << " frames");
  RPDHMM_CHECK_ARG(std::isfinite(vmax), "feature_variances", "X",
                   "features whose variance stays within the range of a double (about 1e308)",
                   "a variance that overflows to inf");
  v = v.cwiseMax(1e-10 * vmax);
  return v;
}

namespace {

// The covariance floor on parameters of a known good shape (see apply_covariance_floor).
void floor_covariances(HmmParams& p, const VectorXd& variances, double floor) {
  check_floor_args(p, variances, floor);
  if (floor == 0.0) return;
  const Index N = p.n_states(), D = p.dim();
  if (p.covariance_type == CovarianceType::kDiagonal) {
    for (Index i = 0; i < N; ++i)
      p.covars.row(i) = p.covars.row(i).cwiseMax(floor * variances.transpose());
    return;
  }
  const VectorXd sd = variances.cwiseSqrt();
  const VectorXd inv_sd = sd.cwiseInverse();
  Eigen::LLT<Eigen::MatrixXd> llt(D);
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(D);
  for (Index i = 0; i < N; ++i) {
    auto block = p.covars.middleRows(i * D, D);
    Eigen::MatrixXd c = inv_sd.asDiagonal() * Eigen::MatrixXd(block) * inv_sd.asDiagonal();
    c = 0.5 * (c + c.transpose());
    llt.compute(c - floor * Eigen::MatrixXd::Identity(D, D));
    if (llt.info() == Eigen::Success && (llt.matrixLLT().diagonal().array() > 0.0).all()) continue;
    eig.compute(c);
    const VectorXd lam = eig.eigenvalues().cwiseMax(floor);
    c = eig.eigenvectors() * lam.asDiagonal() * eig.eigenvectors().transpose();
    c = sd.asDiagonal() * c * sd.asDiagonal();
    block = 0.5 * (c + c.transpose());
  }
}

}  // namespace

void apply_covariance_floor(HmmParams& p, const VectorXd& variances, double floor) {
  check_gaussian_params(p, "apply_covariance_floor");
  HmmParams floored = p;
  floor_covariances(floored, variances, floor);
  // Covariances scaled by variances far from their size can overflow.
  RPDHMM_CHECK_ARG(floored.covars.allFinite(), "apply_covariance_floor", "variances",
                   "variances on the scale of the covariances (their ratios and products stay "
                   "within the range of a double)",
                   "a floored covariance that overflows to inf or NaN");
  p.covars = std::move(floored.covars);
}

namespace {

// Means and covariances estimated from data (uniform segmentation, an
// M-step) must be finite: sums of squares of finite data can overflow.
void check_statistics(const HmmParams& p, const char* function) {
  RPDHMM_CHECK_ARG(p.means.allFinite() && p.covars.allFinite(), function, "X",
                   "frames whose sums and sums of squares stay within the range of a double "
                   "(about 1e308)",
                   "state means or covariances that overflow to inf or NaN");
}

}  // namespace

namespace {

// The M-step of fit_em on statistics gathered about p's current means; the
// estimates must be finite before they are floored.
void m_step(HmmParams& p, const Stats& total, const VectorXd& variances, double floor,
            const char* function) {
  const Index N = p.n_states(), D = p.dim();
  const bool full = p.covariance_type == CovarianceType::kFull;
  for (Index i = 0; i < N; ++i) {
    const double occ = total.occupancy[i];
    if (!(occ >= kMinOccupancy)) continue;
    const Eigen::RowVectorXd dm = total.first.row(i) / occ;
    p.means.row(i) += dm;
    if (full) {
      Eigen::MatrixXd c = total.second.middleRows(i * D, D) / occ - dm.transpose() * dm;
      p.covars.middleRows(i * D, D) = 0.5 * (c + c.transpose());
    } else {
      p.covars.row(i) = total.second.row(i) / occ - dm.array().square().matrix();
    }
  }
  for (Index i = 0; i + 1 < N; ++i) {
    const double s = total.trans.row(i).sum();
    if (s > 0.0) p.transitions.row(i) = total.trans.row(i) / s;
  }
  check_statistics(p, function);
  floor_covariances(p, variances, floor);
}

}  // namespace

HmmParams uniform_segmentation(const MatrixCRef& X, const IndexVectorCRef& lengths, Index n_states,
                               CovarianceType covariance_type, bool allow_skip,
                               bool end_in_last_state, double covar_floor) {
  const char* fn = "uniform_segmentation";
  RPDHMM_CHECK_ARG(n_states >= 1, fn, "n_states", "an integer >= 1", n_states);
  RPDHMM_CHECK_ARG(covariance_type == CovarianceType::kFull ||
                       covariance_type == CovarianceType::kDiagonal,
                   fn, "covariance_type", "CovarianceType::kFull or kDiagonal",
                   "the value " << static_cast<int>(covariance_type));
  RPDHMM_CHECK_ARG(std::isfinite(covar_floor) && covar_floor >= 0.0, fn, "covar_floor",
                   "a finite number >= 0", covar_floor);
  RPDHMM_CHECK_ARG(X.cols() >= 1, fn, "X", "a (T, D) array with D >= 1",
                   "shape " << detail::shape_str(X.rows(), X.cols()));
  std::ostringstream why;
  why << "uniform segmentation gives each of the " << n_states << " states a frame";
  const Sequences seq = check_sequences(X, lengths, X.cols(), n_states, fn, why.str().c_str());
  const Index N = n_states, D = X.cols(), L = seq.count();
  const bool full = covariance_type == CovarianceType::kFull;
  // t N < T N for the state of a frame, and the N D^2 covariances, counted first.
  detail::checked_product(fn, "n_states", {seq.max_length, N});
  detail::checked_product(fn, "n_states", {N, D, full ? D : 1});
  auto state_of = [&](Index t, Index T) { return t * N / T; };
  VectorXd count = VectorXd::Zero(N);
  RowMatrixXd sum = RowMatrixXd::Zero(N, D);
  for (Index l = 0; l < L; ++l)
    for (Index t = 0, T = seq.length(l); t < T; ++t) {
      const Index i = state_of(t, T);
      count[i] += 1.0;
      sum.row(i) += X.row(seq.offsets[l] + t);
    }
  HmmParams p;
  p.covariance_type = covariance_type;
  p.allow_skip = allow_skip;
  p.end_in_last_state = end_in_last_state;
  p.means = sum.array().colwise() / count.array();
  p.covars.setZero(full ? N * D : N, D);
  std::vector<double> dev(static_cast<size_t>(D));
  for (Index l = 0; l < L; ++l)
    for (Index t = 0, T = seq.length(l); t < T; ++t) {
      const Index i = state_of(t, T);
      for (Index a = 0; a < D; ++a) dev[a] = X(seq.offsets[l] + t, a) - p.means(i, a);
      if (full) {
        for (Index a = 0; a < D; ++a)
          for (Index b = 0; b < D; ++b) p.covars(i * D + a, b) += dev[a] * dev[b];
      } else {
        for (Index a = 0; a < D; ++a) p.covars(i, a) += dev[a] * dev[a];
      }
    }
  for (Index i = 0; i < N; ++i) {
    if (full)
      p.covars.middleRows(i * D, D) /= count[i];
    else
      p.covars.row(i) /= count[i];
  }
  p.transitions.setZero(N, 3);
  for (Index i = 0; i < N; ++i) {
    if (i == N - 1) {
      p.transitions(i, 0) = 1.0;
      continue;
    }
    const double d = count[i] / static_cast<double>(L);
    const double stay = d / (d + 1.0), rest = 1.0 - stay;
    p.transitions(i, 0) = stay;
    if (allow_skip && i + 2 < N) {
      p.transitions(i, 1) = 0.9 * rest;
      p.transitions(i, 2) = 0.1 * rest;
    } else {
      p.transitions(i, 1) = rest;
    }
  }
  check_statistics(p, fn);
  if (covar_floor > 0.0) {
    floor_covariances(p, feature_variances(X), covar_floor);
    check_statistics(p, fn);
  }
  return p;
}

EmResult fit_em(const HmmParams& initial, const MatrixCRef& X, const IndexVectorCRef& lengths,
                const EmOptions& options) {
  check_em_options(options);
  check_param_values(initial, "fit_em");
  const Sequences seq = check_model_sequences(initial, X, lengths, "fit_em");
  const VectorXd variances =
      options.covar_floor > 0.0 ? feature_variances(X) : VectorXd::Ones(initial.dim());
  const Index N = initial.n_states(), D = initial.dim();
  const bool full = initial.covariance_type == CovarianceType::kFull;
  const double n_frames = static_cast<double>(X.rows());

  EmResult r;
  r.params = initial;
  HmmParams& p = r.params;
  std::vector<Stats> blocks;
  Stats total;
  VectorXd ll;
  const VectorXd xmax = feature_magnitudes(X);
  Prepared m = prepare(p, "fit_em");
  std::vector<Worker> workers = make_workers(m, workers_for(options.n_threads, seq.count()));
  for (int it = 0;; ++it) {
    if (it > 0) m = prepare(p, "fit_em");
    check_emission_range(m, xmax, "fit_em");
    const bool last = it == options.n_iter;
    run_estep(m, X, seq, workers, ForwardAlgorithm::kScaled, last, &blocks, ll);
    check_log_likelihoods(ll, "fit_em");
    double sum = 0.0;
    for (Index l = 0; l < ll.size(); ++l) {
      RPDHMM_CHECK_ARG(
          ll[l] > kNegInf, "fit_em", "X", "sequences with an admissible state path",
          "sequence " << l << " with probability 0 under the model of iteration " << it);
      sum += ll[l];
    }
    RPDHMM_CHECK_ARG(std::isfinite(sum), "fit_em", "X",
                     "sequences whose total log-likelihood stays within the range of a double",
                     sum << " at iteration " << it);
    r.log_likelihoods.push_back(sum);
    if (it > 0) {
      const double gain = (sum - r.log_likelihoods[static_cast<size_t>(it) - 1]) / n_frames;
      if (gain < options.tol) {
        r.converged = true;
        break;
      }
    }
    if (last) break;

    // M-step on the statistics reduced in block order.
    total.reset(N, D, full);
    for (const Stats& b : blocks) total.add(b);
    m_step(p, total, variances, options.covar_floor, "fit_em");
    r.n_iter = it + 1;
  }
  return r;
}

std::vector<EmResult> leave_one_out(const HmmParams& model, const MatrixCRef& X,
                                    const IndexVectorCRef& lengths, const EmOptions& options) {
  const char* fn = "leave_one_out";
  check_em_options(options);
  check_param_values(model, fn);
  const Sequences seq = check_model_sequences(model, X, lengths, fn);
  const Index L = seq.count(), N = model.n_states(), D = model.dim();
  RPDHMM_CHECK_ARG(L >= 2, fn, "lengths", "at least 2 sequences (one is left out)",
                   L << " sequence");
  const bool full = model.covariance_type == CovarianceType::kFull;
  // One E-step under `model`, keeping the statistics of every sequence.
  const Prepared m = prepare(model, fn);
  check_emission_range(m, feature_magnitudes(X), fn);
  std::vector<Worker> workers = make_workers(m, resolve_threads(options.n_threads, L));
  std::vector<Stats> stats(static_cast<size_t>(L));
  VectorXd ll(L);
  const Index stride = X.outerStride();
  parallel_for(L, static_cast<int>(workers.size()), [&](Index l, int w) {
    stats[l].reset(N, D, full);
    ll[l] = workers[w].estep(X.data() + seq.offsets[l] * stride, stride, seq.length(l),
                             ForwardAlgorithm::kScaled, &stats[l], nullptr);
  });
  check_log_likelihoods(ll, fn);
  for (Index l = 0; l < L; ++l)
    RPDHMM_CHECK_ARG(ll[l] > kNegInf, fn, "X", "sequences with an admissible state path",
                     "sequence " << l << " with probability 0 under the model");
  Stats total;
  total.reset(N, D, full);
  for (const Stats& s : stats) total.add(s);
  // Per-sequence feature sums about the overall mean give every fold's
  // feature variances (the floor's scale) without another pass over X.
  const Eigen::RowVectorXd centre = X.colwise().mean();
  RowMatrixXd s1(L, D), s2(L, D);
  for (Index l = 0; l < L; ++l) {
    const auto rows = X.middleRows(seq.offsets[l], seq.length(l)).rowwise() - centre;
    s1.row(l) = rows.colwise().sum();
    s2.row(l) = rows.array().square().colwise().sum().matrix();
  }
  const Eigen::RowVectorXd S1 = s1.colwise().sum(), S2 = s2.colwise().sum();

  std::vector<EmResult> out(static_cast<size_t>(L));
  for (Index l = 0; l < L; ++l) {
    EmResult& r = out[static_cast<size_t>(l)];
    r.params = model;
    Stats fold = total;
    fold.occupancy -= stats[l].occupancy;
    fold.first -= stats[l].first;
    fold.second -= stats[l].second;
    fold.trans -= stats[l].trans;
    fold.occupancy = fold.occupancy.cwiseMax(0.0);  // rounding of the differences
    fold.trans = fold.trans.cwiseMax(0.0);
    VectorXd variances = VectorXd::Ones(D);
    if (options.covar_floor > 0.0) {
      const double n = static_cast<double>(X.rows() - seq.length(l));
      const Eigen::RowVectorXd mean = (S1 - s1.row(l)) / n;
      VectorXd v = ((S2 - s2.row(l)) / n - mean.array().square().matrix()).transpose();
      const double vmax = v.maxCoeff();
      RPDHMM_CHECK_ARG(vmax > 0.0, fn, "X", "at least one feature that varies without each sequence",
                       "every feature constant over all sequences but " << l);
      variances = v.cwiseMax(1e-10 * vmax);
    }
    m_step(r.params, fold, variances, options.covar_floor, fn);
    check_statistics(r.params, fn);
    r.n_iter = 1;
    if (options.n_iter > 0) {
      RowMatrixXd others(X.rows() - seq.length(l), D);
      IndexVector others_len(L - 1);
      for (Index j = 0, row = 0, k = 0; j < L; ++j) {
        if (j == l) continue;
        others.middleRows(row, seq.length(j)) = X.middleRows(seq.offsets[j], seq.length(j));
        row += seq.length(j);
        others_len[k++] = seq.length(j);
      }
      EmResult refined = fit_em(r.params, others, others_len, options);
      refined.n_iter += 1;
      r = std::move(refined);
    }
  }
  return out;
}

}  // namespace rpdhmm
