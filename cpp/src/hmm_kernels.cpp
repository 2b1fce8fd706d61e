// The kernels of the left-to-right HMM (see hmm_kernels.hpp): emissions,
// the scaled and log-space forward-backward, Viterbi, and the E-step over
// all sequences.
#include "hmm_kernels.hpp"

#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <sstream>

#include "parallel.hpp"
#include "rpdhmm/check.hpp"
#include "spd.hpp"

namespace rpdhmm {
namespace hmm_detail {

using detail::parallel_for;
using detail::resolve_threads;

namespace {

const char* topology_name(bool allow_skip) { return allow_skip ? "with skips" : "without skips"; }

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

// Fixed partition of the sequences into contiguous blocks (independent of threads).
std::vector<Index> block_bounds(Index n_sequences) {
  const Index n_blocks = std::min(n_sequences, kMaxBlocks);
  std::vector<Index> b(static_cast<size_t>(n_blocks) + 1);
  for (Index k = 0; k <= n_blocks; ++k) b[k] = k * n_sequences / n_blocks;
  return b;
}

}  // namespace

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
      RPDHMM_CHECK_ARG(
          bound < kLimit, function, "X",
          "frames the model can score: the whitened deviations Sigma_i^-1/2 (x - "
          "mu_i) within the range of a double (about 1e308)",
          "frames of magnitude up to " << xmax.maxCoeff() << ", too large for state " << i);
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

Worker::Worker(const Prepared& m) : m_(&m), acc_(accumulate_for(m.D)) {
  z_.assign(static_cast<size_t>(m.padded_states), 0.0);
  emit_ = emissions_for(m);
  beta_.assign(static_cast<size_t>(m.N) + 2, 0.0);
  tmp_.assign(static_cast<size_t>(m.N) + 2, 0.0);
  gamma_.assign(static_cast<size_t>(m.N), 0.0);
  exp_work_.setZero((m.N + kExpPacket - 1) / kExpPacket * kExpPacket);
  scratch_.reset(m.N, m.D, m.full);
}

// Forward log-likelihood, in O(N) memory.
double Worker::score(const double* x, Index stride, Index T, ForwardAlgorithm algorithm) {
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
double Worker::estep(const double* x, Index stride, Index T, ForwardAlgorithm algorithm,
                     Stats* stats, double* gamma_out) {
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
double Worker::viterbi(const double* x, Index stride, Index T, Index* states) {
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

void Worker::ensure(Index T) {
  const size_t need = static_cast<size_t>(T * m_->N);
  if (e_.size() < need) {
    e_.resize(need);
    a_.resize(need);
  }
  if (inv_c_.size() < static_cast<size_t>(T)) inv_c_.resize(static_cast<size_t>(T));
}

// log b_i(x_t) of every state for T frames into out (T x N).
void Worker::emissions(const double* x, Index stride, Index T, double* out) {
  const Index blocks = m_->padded_states / kStateBlock;
  for (Index t = 0; t < T; ++t) emit_(*m_, x + t * stride, 0, blocks, z_.data(), out + t * m_->N);
}

// One scaled forward step for frame x: cur = (prev A) .* B / c, returning
// the scale c (0 when it falls below kMinScale). Only the states with
// predicted mass (prev A)_j > 0 matter: their emissions are computed, the
// offset is the largest of their log-densities, and e receives
// B_j = b_j(x) / e^offset for them and 0 for the others (whose value cannot
// reach any posterior: every path into them has probability 0).
double Worker::scaled_step(const double* prev, const double* x, double* e, double* cur,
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
void Worker::log_step(const double* prev, const double* e, double* cur) const {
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

double Worker::final_log_likelihood(const double* last, bool log_space) const {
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
bool Worker::forward_streaming(const double* x, Index stride, Index T, bool log_space, double* ll) {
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
bool Worker::forward_scaled(const double* x, Index stride, Index T, double* ll) {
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

bool Worker::visit(const double* x, Index stride, Index t, const double* gamma, Stats* acc,
                   double* gamma_out) {
  const Index N = m_->N;
  double sum = 0.0;
  for (Index j = 0; j < N; ++j) sum += gamma[j];
  if (!(std::abs(sum - 1.0) <= kPosteriorSumTolerance)) return false;
  if (acc) acc_(*m_, x + t * stride, gamma, *acc);
  if (gamma_out) std::copy(gamma, gamma + N, gamma_out + t * N);
  return true;
}

bool Worker::backward_scaled(const double* x, Index stride, Index T, Stats* acc,
                             double* gamma_out) {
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
double Worker::forward_log(Index T) {
  const Index N = m_->N;
  for (Index t = 0; t < T; ++t)
    log_step(t ? a_.data() + (t - 1) * N : nullptr, e_.data() + t * N, a_.data() + t * N);
  return final_log_likelihood(a_.data() + (T - 1) * N, true);
}

void Worker::backward_log(const double* x, Index stride, Index T, double ll, Stats* acc,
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

void Worker::visit_log(const double* x, Index stride, Index t, const double* gamma, Stats* acc,
                       double* gamma_out) {
  if (acc) acc_(*m_, x + t * stride, gamma, *acc);
  if (gamma_out) std::copy(gamma, gamma + m_->N, gamma_out + t * m_->N);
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

// The shapes of means and covars, the covariance type and finite values:
// what every function that reads the state Gaussians needs.
void check_gaussian_params(const HmmParams& p, const char* function) {
  const Index N = p.means.rows(), D = p.means.cols();
  RPDHMM_CHECK_ARG(
      p.covariance_type == CovarianceType::kFull || p.covariance_type == CovarianceType::kDiagonal,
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

}  // namespace hmm_detail
}  // namespace rpdhmm
