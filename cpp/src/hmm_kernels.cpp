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
#include <type_traits>

#if defined(__SSE2__) || defined(_M_X64)
#include <xmmintrin.h>
#define RPDHMM_HMM_MXCSR 1
#endif
#if defined(__AVX2__) && defined(__FMA__)
#include <immintrin.h>
#define RPDHMM_HMM_PIPELINED 1
#endif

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

// Denormal operands and results read and flushed as zero (x86 MXCSR DAZ and
// FTZ) while an object lives, the thread's mode restored after. In the
// scaled recursions the values of states far from the data fall below the
// normal range (2.2e-308), where every operation on them would take a
// microcode assist of some hundred cycles. Flushing them changes nothing
// that stands: such a value is a weak node (below kWeakValue), and the
// backward pass bounds what it could carry (Worker::backward_scaled). On
// other processors the guard does nothing and the values underflow
// gradually, with the same bound.
class FlushDenormals {
 public:
#ifdef RPDHMM_HMM_MXCSR
  // Only the two mode bits are restored: exception flags raised in between stay raised.
  FlushDenormals() : saved_(_mm_getcsr() & kModes) { _mm_setcsr(_mm_getcsr() | kModes); }
  ~FlushDenormals() { _mm_setcsr((_mm_getcsr() & ~kModes) | saved_); }
#else
  FlushDenormals() = default;
#endif
  FlushDenormals(const FlushDenormals&) = delete;
  FlushDenormals& operator=(const FlushDenormals&) = delete;

#ifdef RPDHMM_HMM_MXCSR
 private:
  static constexpr unsigned kModes = 0x8040u;  // FTZ | DAZ
  unsigned saved_;
#endif
};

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

using Packet = Eigen::Array<double, kLanes, 1>;
using PacketMap = Eigen::Map<const Packet>;

// The lanes of p summed in order.
inline double lane_sum(const Packet& p) {
  double s = p[0];
  for (Index k = 1; k < kLanes; ++k) s += p[k];
  return s;
}

template <int DS, bool Full>
void accumulate_state(const Prepared& m, Index i, const double* xs, Index xstride,
                      const double* g, Index begin, Index end, Stats& s) {
  // Lane sums of one state: occupancy, D first moments and the packed lower
  // triangle (full) or the diagonal of the scatter; a fixed D keeps them in
  // registers (or a fixed stack frame), a runtime D in a local vector.
  const Index D = DS > 0 ? DS : m.D;
  const Index P = Full ? D * (D + 1) / 2 : D;
  Packet fixed_first[DS > 0 ? DS : 1], fixed_second[DS > 0 ? (Full ? DS * (DS + 1) / 2 : DS) : 1];
  Packet fixed_dev[DS > 0 ? DS : 1];
  std::vector<Packet> dyn;
  Packet* first = fixed_first;
  Packet* second = fixed_second;
  Packet* dev = fixed_dev;
  if (DS <= 0) {
    dyn.resize(static_cast<size_t>(2 * D + P));
    first = dyn.data();
    dev = first + D;
    second = dev + D;
  }
  const double* mu = m.means.data() + i * D;
  Packet occ = Packet::Zero();
  for (Index k = 0; k < D; ++k) first[k] = Packet::Zero();
  for (Index k = 0; k < P; ++k) second[k] = Packet::Zero();
  for (Index t = begin; t < end; t += kLanes) {
    const Packet w = PacketMap(g + t);
    occ += w;
    for (Index k = 0; k < D; ++k) dev[k] = PacketMap(xs + k * xstride + t) - mu[k];
    for (Index k = 0; k < D; ++k) {
      const Packet wd = w * dev[k];
      first[k] += wd;
      if (Full) {
        Packet* row = second + k * (k + 1) / 2;
        for (Index l = 0; l <= k; ++l) row[l] += wd * dev[l];
      } else {
        second[k] += wd * dev[k];
      }
    }
  }
  s.occupancy[i] += lane_sum(occ);
  for (Index k = 0; k < D; ++k) s.first(i, k) += lane_sum(first[k]);
  if (Full) {
    for (Index k = 0; k < D; ++k)
      for (Index l = 0; l <= k; ++l) {
        const double v = lane_sum(second[k * (k + 1) / 2 + l]);
        s.second(i * D + k, l) += v;
        if (l != k) s.second(i * D + l, k) += v;
      }
  } else {
    for (Index k = 0; k < D; ++k) s.second(i, k) += lane_sum(second[k]);
  }
}

// G packets of frames from frame t: their FMA chains are independent, so the
// kernel runs at the FMA throughput rather than its latency.
template <int DS, bool Full, int G>
inline void emission_packets(const double* w, const double* bias, double ln, const double* xs,
                             Index xstride, Index t, Index dim, double* o) {
  const Index D = DS > 0 ? DS : dim;
  Packet q[G], z[G];
  for (Index g = 0; g < G; ++g) q[g] = Packet::Zero();
#pragma GCC unroll 18
  for (Index k = 0; k < D; ++k) {
    const double* wk = w + k * (k + 1) / 2;
    for (Index g = 0; g < G; ++g) z[g] = Packet::Constant(-bias[k]);
#pragma GCC unroll 18
    for (Index l = Full ? 0 : k; l <= k; ++l) {
      const double wl = wk[l];
      const double* xl = xs + l * xstride + t;
      for (Index g = 0; g < G; ++g) z[g] += wl * PacketMap(xl + g * kLanes);
    }
    for (Index g = 0; g < G; ++g) q[g] += z[g].square();
  }
  for (Index g = 0; g < G; ++g) Eigen::Map<Packet>(o + t + g * kLanes) = ln - 0.5 * q[g];
}

template <int DS, bool Full>
void emissions_tile(const Prepared& m, const double* xs, Index xstride, Index n, double* out,
                    Index ostride) {
  constexpr int G = kGroup;
  const Index D = DS > 0 ? DS : m.D, N = m.N;
  const Index P = D * (D + 1) / 2;
  for (Index i = 0; i < N; ++i) {
    const double* w = m.tri.data() + i * P;
    const double* bias = m.bias.data() + i * D;
    const double ln = m.log_norm[i];
    double* o = out + i * ostride;
    Index t = 0;
    for (; t + G * kLanes <= n; t += G * kLanes)
      emission_packets<DS, Full, G>(w, bias, ln, xs, xstride, t, D, o);
    for (; t < n; t += kLanes) emission_packets<DS, Full, 1>(w, bias, ln, xs, xstride, t, D, o);
  }
}

// emission_packets for the packet of frames [t, t + kLanes) and every state.
template <int DS, bool Full>
void emissions_packet(const Prepared& m, const double* xs, Index xstride, Index t, double* out,
                      Index ostride) {
  const Index D = DS > 0 ? DS : m.D, N = m.N;
  const Index P = D * (D + 1) / 2;
  for (Index i = 0; i < N; ++i)
    emission_packets<DS, Full, 1>(m.tri.data() + i * P, m.bias.data() + i * D, m.log_norm[i], xs,
                                  xstride, t, D, out + i * ostride);
}

template <bool Full>
AccumulateFn accumulate_for_dim(Index D) {
  switch (D) {
    case 3:
      return &accumulate_state<3, Full>;
    case 6:
      return &accumulate_state<6, Full>;
    case 9:
      return &accumulate_state<9, Full>;
    case 18:
      return &accumulate_state<18, Full>;
    default:
      return &accumulate_state<0, Full>;
  }
}

template <bool Full>
EmissionFn emissions_for_dim(Index D) {
  switch (D) {
    case 3:
      return &emissions_tile<3, Full>;
    case 6:
      return &emissions_tile<6, Full>;
    case 9:
      return &emissions_tile<9, Full>;
    case 18:
      return &emissions_tile<18, Full>;
    default:
      return &emissions_tile<0, Full>;
  }
}

template <bool Full>
EmissionPacketFn emissions_packet_for_dim(Index D) {
  switch (D) {
    case 3:
      return &emissions_packet<3, Full>;
    case 6:
      return &emissions_packet<6, Full>;
    case 9:
      return &emissions_packet<9, Full>;
    case 18:
      return &emissions_packet<18, Full>;
    default:
      return &emissions_packet<0, Full>;
  }
}

EmissionPacketFn emissions_packet_for(const Prepared& m) {
  return m.full ? emissions_packet_for_dim<true>(m.D) : emissions_packet_for_dim<false>(m.D);
}

AccumulateFn accumulate_for(const Prepared& m) {
  return m.full ? accumulate_for_dim<true>(m.D) : accumulate_for_dim<false>(m.D);
}

EmissionFn emissions_for(const Prepared& m) {
  return m.full ? emissions_for_dim<true>(m.D) : emissions_for_dim<false>(m.D);
}

// Rows [0, T) of x (row stride `stride`, D features) into dst by feature,
// dst[d*dstride + t], with zeros in [T, padded).
void transpose_frames(const double* x, Index stride, Index T, Index D, double* dst,
                      Index dstride, Index padded) {
  for (Index d = 0; d < D; ++d) {
    double* row = dst + d * dstride;
    for (Index t = 0; t < T; ++t) row[t] = x[t * stride + d];
    for (Index t = T; t < padded; ++t) row[t] = 0.0;
  }
}

Index round_up(Index n, Index k) { return (n + k - 1) / k * k; }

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

void check_model_sequence_list(const HmmParams& p, const std::vector<SequenceView>& sequences,
                               const char* function) {
  RPDHMM_CHECK_ARG(!sequences.empty(), function, "sequences", "at least one sequence",
                   "an empty list");
  const Index min_len = min_sequence_length(p.n_states(), p.allow_skip, p.end_in_last_state);
  for (size_t l = 0; l < sequences.size(); ++l) {
    const SequenceView& S = sequences[l];
    RPDHMM_CHECK_ARG(S.cols() == p.dim(), function, "sequences",
                     "(T, D) arrays of feature frames with D = " << p.dim(),
                     "shape " << detail::shape_str(S.rows(), S.cols()) << " for sequence " << l);
    RPDHMM_CHECK_ARG(S.rows() >= 1, function, "sequences", "sequences of at least one frame",
                     "0 frames in sequence " << l);
    RPDHMM_CHECK_ARG(S.rows() >= min_len, function, "sequences",
                     "sequences of at least " << min_len << " frames (" << min_length_reason(p)
                                              << ")",
                     S.rows() << " frames in sequence " << l);
    const Index bad = detail::first_non_finite(S);
    RPDHMM_CHECK_ARG(bad < 0, function, "sequences", "finite values",
                     "a NaN or infinite value in row " << bad << " of sequence " << l);
  }
}

Prepared prepare(const HmmParams& p, const char* function) {
  Prepared m;
  m.N = p.n_states();
  m.D = p.dim();
  m.full = p.covariance_type == CovarianceType::kFull;
  m.end = p.end_in_last_state;
  m.means = p.means;
  const Index N = m.N, D = m.D;
  const Index P = D * (D + 1) / 2;
  m.tri.assign(static_cast<size_t>(N * P), 0.0);
  m.bias.assign(static_cast<size_t>(N * D), 0.0);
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
      m.bias[i * D + k] = wmu[k];
      for (Index l = 0; l <= k; ++l) m.tri[i * P + k * (k + 1) / 2 + l] = w(k, l);
    }
    m.log_norm[i] = -0.5 * (static_cast<double>(D) * kLog2Pi + log_det);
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
  m.Np = round_up(N, kStatePacket);
  const size_t np = static_cast<size_t>(m.Np + kStatePacket);
  for (auto* v : {&m.fstay, &m.fnext, &m.fskip, &m.bstay, &m.bnext, &m.bskip}) v->assign(np, 0.0);
  for (Index j = 0; j < N; ++j) {
    m.fstay[j] = m.bstay[j] = p.transitions(j, 0);
    m.bnext[j] = p.transitions(j, 1);
    m.bskip[j] = p.transitions(j, 2);
    if (j >= 1) m.fnext[j] = p.transitions(j - 1, 1);
    if (j >= 2) m.fskip[j] = p.transitions(j - 2, 2);
  }
  // the transitions a path can take within the N states
  for (Index j = 0; j < N; ++j) {
    if (m.fskip[j] > 0.0) m.reach = 2;
    if (m.fnext[j] > 0.0) m.reach = std::max<Index>(m.reach, 1);
  }
  m.lstay.resize(n);
  m.lnext.resize(n);
  m.lskip.resize(n);
  for (size_t i = 0; i < n; ++i) {
    m.lstay[i] = safe_log(m.stay[i]);
    m.lnext[i] = safe_log(m.next[i]);
    m.lskip[i] = safe_log(m.skip[i]);
  }
  const Index Np = m.Np;
  m.log_into.assign(static_cast<size_t>(3 * Np), kNegInf);
  m.log_out.assign(static_cast<size_t>(3 * Np), kNegInf);
  for (Index j = 0; j < N; ++j) {
    m.log_into[j] = m.lstay[j];
    if (j >= 1) m.log_into[Np + j] = m.lnext[j - 1];
    if (j >= 2) m.log_into[2 * Np + j] = m.lskip[j - 2];
    m.log_out[j] = m.lstay[j];
    m.log_out[Np + j] = m.lnext[j];
    m.log_out[2 * Np + j] = m.lskip[j];
  }
  return m;
}

// Largest |x_d| of every feature d of X (finite, at least one frame).
VectorXd feature_magnitudes(const MatrixCRef& X) {
  // Row by row: X is row-major, so each row is one contiguous read.
  Eigen::RowVectorXd m = X.row(0).cwiseAbs();
  for (Index t = 1; t < X.rows(); ++t) m = m.cwiseMax(X.row(t).cwiseAbs());
  return m.transpose();
}

void check_emission_range(const Prepared& m, const VectorXd& xmax, const char* function) {
  constexpr double kLimit = 0.5 * std::numeric_limits<double>::max();
  const Index D = m.D, P = D * (D + 1) / 2;
  for (Index i = 0; i < m.N; ++i) {
    for (Index k = 0; k < D; ++k) {
      double bound = std::abs(m.bias[i * D + k]);
      for (Index l = m.full ? 0 : k; l <= k; ++l)
        bound += std::abs(m.tri[i * P + k * (k + 1) / 2 + l]) * xmax[l];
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

Worker::Worker(const Prepared& m)
    : m_(&m),
      acc_(accumulate_for(m)),
      emit_(emissions_for(m)),
      emit_packet_(emissions_packet_for(m)) {
  beta_.assign(static_cast<size_t>(m.Np + kStatePacket), 0.0);
  tmp_.assign(static_cast<size_t>(m.Np + kStatePacket), 0.0);
  gamma_.assign(static_cast<size_t>(m.Np), 0.0);
  xt_.assign(static_cast<size_t>(m.D * kTile), 0.0);
  lt_.assign(static_cast<size_t>(m.N * kTile), 0.0);
  et_.assign(static_cast<size_t>(m.Np * kTile), 0.0);
  mt_.assign(static_cast<size_t>(kTile), 0.0);
  at_.assign(static_cast<size_t>(kTile), 0.0);
  exp_work_.setZero((m.N + kExpPacket - 1) / kExpPacket * kExpPacket);
  span_.assign(static_cast<size_t>(m.N), {0, 0});
  for (Index k = 0; k < kStatePacket; ++k) lane_[k] = static_cast<double>(k);
  if (pipelined_packets() > 0) {
    const Index rows = kPipelineRing * kLanes;
    lt2_.assign(static_cast<size_t>(m.N * rows), 0.0);
    eb2_.assign(static_cast<size_t>(rows * m.Np), 0.0);
    mt2_.assign(static_cast<size_t>(rows), 0.0);
    at2_.assign(static_cast<size_t>(rows), 0.0);
  }
}

int Worker::pipelined_packets() const {
  if (kLanes != 4 || kStatePacket != 4) return 0;
  const Index np = m_->Np / kStatePacket;
  return np <= kMaxPipelinedPackets ? static_cast<int>(np) : 0;
}

#ifdef RPDHMM_HMM_PIPELINED
template <class F>
decltype(auto) Worker::with_packets(F&& f) const {
  const bool skip = m_->reach == 2;  // else every skip's transition is 0, its log -inf
  auto run = [&](auto np) -> decltype(auto) {
    return skip ? f(np, std::true_type{}) : f(np, std::false_type{});
  };
  static_assert(kMaxPipelinedPackets == 5, "one case per packet count");
  switch (pipelined_packets()) {
    case 1: return run(std::integral_constant<int, 1>{});
    case 2: return run(std::integral_constant<int, 2>{});
    case 3: return run(std::integral_constant<int, 3>{});
    case 4: return run(std::integral_constant<int, 4>{});
    default: return run(std::integral_constant<int, 5>{});
  }
}
#endif

// The scaled forward pass checked by a backward pass, else log space.
double Worker::score(const double* x, Index stride, Index T, ForwardAlgorithm algorithm) {
  if (algorithm == ForwardAlgorithm::kScaled && T * (m_->Np + kRowPad) <= kMaxScoreRowEntries) {
    ensure(T, /*posteriors=*/false);
    transpose_frames(x, stride, T, m_->D, xs_.data(), tp_, tp_);
    const FlushDenormals flush;
    double ll = 0.0;
    if (forward_scaled(T, &ll) && weak_share(T) <= kMaxWeakShare) {
      recursion_ = Recursion::kScaled;
      return ll;
    }
  }
  recursion_ = Recursion::kLog;
  return forward_log_streaming(x, stride, T);
}

// Forward-backward. Adds the sequence's statistics to `stats` (if given)
// and writes its posteriors to `gamma_out` (T x N, if given). Returns the
// log-likelihood; -inf (nothing added) when no path is admissible.
double Worker::estep(const double* x, Index stride, Index T, ForwardAlgorithm algorithm,
                     Stats* stats, double* gamma_out) {
  const bool acc = stats != nullptr;
  ensure(T, acc);
  transpose_frames(x, stride, T, m_->D, xs_.data(), tp_, tp_);
  spans_ready_ = false;
  recursion_ = Recursion::kLog;
  if (algorithm == ForwardAlgorithm::kScaled) {
    const FlushDenormals flush;
    double ll = 0.0;
    if (forward_scaled(T, &ll) && backward_scaled(T, acc, gamma_out)) {
      recursion_ = Recursion::kScaled;
      if (stats) accumulate(T, *stats);
      return ll;
    }
  }
  {
    double ll = 0.0;
    if (log_space_packets(T, acc, gamma_out, &ll)) {
      if (ll != kNegInf && stats) accumulate(T, *stats);
      return ll;
    }
  }
  log_densities(T, e_.data(), m_->N, m_->N);
  double last = 0.0;
  const double ll = forward_log(T, &last);
  if (ll == kNegInf) return ll;
  backward_log(T, last, acc, gamma_out);
  if (stats) accumulate(T, *stats);
  return ll;
}

// Viterbi path into states (T entries); returns its log-probability.
double Worker::viterbi(const double* x, Index stride, Index T, Index* states) {
  const Index N = m_->N;
  back_.resize(static_cast<size_t>(T * N));
  std::vector<double> delta(static_cast<size_t>(N) + 2, kNegInf), prev(delta);
  for (Index t0 = 0; t0 < T; t0 += kTile) {
    const Index c = std::min(kTile, T - t0);
    emission_tile(x + t0 * stride, stride, c);
    for (Index k = 0; k < c; ++k) {
      const Index t = t0 + k;
      const double* e = lt_.data() + k;  // state j at e[j * kTile]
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
        delta[j] = best + e[j * kTile];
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

void Worker::ensure(Index T, bool posteriors) {
  const Index N = m_->N, D = m_->D;
  tp_ = round_up(T, kTile);
  const size_t need = static_cast<size_t>(T * (m_->Np + kRowPad));
  if (e_.size() < need) {
    e_.resize(need);
    a_.resize(need);
  }
  if (inv_c_.size() < static_cast<size_t>(T)) inv_c_.resize(static_cast<size_t>(T));
  if (log_scale_.size() < static_cast<size_t>(T)) log_scale_.resize(static_cast<size_t>(T));
  if (xs_.size() < static_cast<size_t>(D * tp_)) xs_.resize(static_cast<size_t>(D * tp_));
  if (!posteriors) return;
  if (gf_.size() < static_cast<size_t>(m_->Np * T)) gf_.resize(static_cast<size_t>(m_->Np * T));
  if (g_.size() < static_cast<size_t>(N * tp_)) g_.resize(static_cast<size_t>(N * tp_));
}

// log b of the c <= kTile frames of x into lt_ (state j, frame k at lt_[j*kTile + k]).
void Worker::emission_tile(const double* x, Index stride, Index c) {
  const Index n = round_up(c, kLanes);
  transpose_frames(x, stride, c, m_->D, xt_.data(), kTile, n);
  emit_(*m_, xt_.data(), kTile, n, lt_.data(), kTile);
}

// log b_i(x_t) of every state for the T frames of xs_ into out: frame t's
// row at out + t * stride, zero from N to `width`.
void Worker::log_densities(Index T, double* out, Index stride, Index width) {
  const Index N = m_->N;
  for (Index t0 = 0; t0 < T; t0 += kTile) {
    const Index c = std::min(kTile, T - t0);
    emit_(*m_, xs_.data() + t0, tp_, round_up(c, kLanes), lt_.data(), kTile);
    for (Index k = 0; k < c; ++k) {
      double* row = out + (t0 + k) * stride;
      for (Index j = 0; j < N; ++j) row[j] = lt_[j * kTile + k];
      for (Index j = N; j < width; ++j) row[j] = 0.0;
    }
  }
}

// For the n frames of the tile lt_: the largest log-density of each frame
// over all states (mt_), the first state that has it (at_), and
// et_ = exp(lt_ - mt_), vectorised over frames. scaled_step uses them when
// that state is among the frame's states with predicted mass: the values are
// then those it would compute itself (the same packet exp of the same
// differences).
void Worker::scale_tile(Index n) {
  const Index N = m_->N;
  for (Index t = 0; t < n; t += kLanes) {
    Packet mx = PacketMap(lt_.data() + t), at = Packet::Zero();
    for (Index j = 1; j < N; ++j) {
      const Packet v = PacketMap(lt_.data() + j * kTile + t);
      at = (v > mx).select(Packet::Constant(static_cast<double>(j)), at);
      mx = mx.max(v);
    }
    Eigen::Map<Packet>(mt_.data() + t) = mx;
    Eigen::Map<Packet>(at_.data() + t) = at;
    for (Index j = 0; j < N; ++j)
      Eigen::Map<Packet>(et_.data() + j * kTile + t) =
          (PacketMap(lt_.data() + j * kTile + t) - mx).exp();
  }
}

// One scaled forward step for frame k of the tile: cur = (prev A) .* B / c,
// returning the scale c (0 when it falls below kMinScale). The states
// [0, hi] are those a path can occupy whatever the values (their predicted
// mass (prev A)_j may have underflowed to 0): the offset is the largest of
// their log-densities (lt_), and e receives B_j = b_j(x) / e^offset for
// them and 0 for the others (no path reaches them). The backward pass reads
// B of every state a path can occupy, which is what bounds the weak nodes.
double Worker::scaled_step(const double* prev, Index k, Index hi, double* e, double* cur,
                           double* log_offset) {
  using Q = Eigen::Array<double, kStatePacket, 1>;
  using QMap = Eigen::Map<const Q>;
  const Index Np = m_->Np;
  cur[-2] = cur[-1] = 0.0;  // what the next step reads before the row
  if (prev == nullptr) {
    for (Index j = 0; j < Np; ++j) cur[j] = 0.0;
    cur[0] = 1.0;
  } else {
    // prev[-2] and prev[-1] are zeros (rows start kRowPad into their buffer).
    const double* fs = m_->fstay.data();
    const double* fn = m_->fnext.data();
    const double* fk = m_->fskip.data();
    for (Index p = 0; p < Np; p += kStatePacket)
      Eigen::Map<Q>(cur + p) = QMap(prev + p) * QMap(fs + p) +
                               QMap(prev + p - 1) * QMap(fn + p) +
                               QMap(prev + p - 2) * QMap(fk + p);
  }
  const Index n = hi + 1;
  const Index best = static_cast<Index>(at_[k]);
  if (best <= hi) {
    // The frame's best state can be occupied: the tile's exponentials (et_
    // has Np rows, zero beyond N).
    *log_offset = mt_[k];
    const double* ex = et_.data() + k;
    for (Index j = 0; j < Np; ++j) e[j] = j <= hi ? ex[j * kTile] : 0.0;
  } else {
    for (Index j = n; j < Np; ++j) e[j] = 0.0;
    // Eigen's vectorised exp, on a copy at the start of an aligned buffer
    // whose length is a multiple of every packet size: every element then
    // goes through the packet exp (the scalar std::exp of a peeled element
    // would round differently, and which elements are peeled would depend
    // on where the heap put the buffer).
    const double* lb = lt_.data() + k;
    double* w = exp_work_.data();
    for (Index j = 0; j < n; ++j) w[j] = lb[j * kTile];
    const double mx = exp_work_.head(n).maxCoeff();  // exact in any order
    *log_offset = mx;
    exp_work_ = (exp_work_ - mx).exp();
    std::copy(w, w + n, e);
  }
  // cur .* B over all packets (zero beyond hi); the scale as lane sums
  // in a fixed order.
  // The lowest value of a state a path can occupy tells whether the frame
  // has weak nodes (backward_scaled).
  Q sum = Q::Zero();
  Q lowest = Q::Constant(std::numeric_limits<double>::infinity());
  for (Index p = 0; p < Np; p += kStatePacket) {
    const Q v = QMap(cur + p) * QMap(e + p);
    Eigen::Map<Q>(cur + p) = v;
    sum += v;
    lowest = lowest.min((lane_ + static_cast<double>(p) <= static_cast<double>(hi))
                            .select(v, Q::Constant(std::numeric_limits<double>::infinity())));
  }
  step_weak_ = !(lowest.minCoeff() >= kWeakValue);
  const double c = (sum[0] + sum[1]) + (sum[2] + sum[3]);
  if (!(c >= kMinScale) || !std::isfinite(c)) return 0.0;
  const double ic = 1.0 / c;
  for (Index p = 0; p < Np; p += kStatePacket) Eigen::Map<Q>(cur + p) *= ic;
  return c;
}

#ifdef RPDHMM_HMM_PIPELINED
namespace {

// Rows of states in packets of four: shifted by one and two states towards
// the end (state j receives state j - 1, j - 2; `below` is the packet before,
// zero for the first) and towards the start (state j receives j + 1, j + 2;
// `above` is the packet after, zero for the last).
inline __m256d from_previous1(__m256d cur, __m256d below) {
#ifdef __AVX512VL__
  return _mm256_castsi256_pd(
      _mm256_alignr_epi64(_mm256_castpd_si256(cur), _mm256_castpd_si256(below), 3));
#else
  return _mm256_blend_pd(_mm256_permute4x64_pd(cur, 0x93), _mm256_permute4x64_pd(below, 0x93),
                         0x1);
#endif
}
inline __m256d from_previous2(__m256d cur, __m256d below) {
  return _mm256_permute2f128_pd(below, cur, 0x21);
}
inline __m256d from_next1(__m256d cur, __m256d above) {
#ifdef __AVX512VL__
  return _mm256_castsi256_pd(
      _mm256_alignr_epi64(_mm256_castpd_si256(above), _mm256_castpd_si256(cur), 1));
#else
  return _mm256_blend_pd(_mm256_permute4x64_pd(cur, 0x39), _mm256_permute4x64_pd(above, 0x39),
                         0x8);
#endif
}
inline __m256d from_next2(__m256d cur, __m256d above) {
  return _mm256_permute2f128_pd(cur, above, 0x21);
}

// (s[0] + s[1]) + (s[2] + s[3]).
inline double pair_sum(__m256d s) {
  const __m128d lo = _mm256_castpd256_pd128(s), hi = _mm256_extractf128_pd(s, 1);
  const __m128d p = _mm_add_pd(_mm_unpacklo_pd(lo, hi), _mm_unpackhi_pd(lo, hi));
  return _mm_cvtsd_f64(_mm_add_sd(p, _mm_unpackhi_pd(p, p)));
}

// exp(x) for x <= 0 (the scaled emissions exp(log b - offset)): x = n ln 2
// + r with |r| <= ln 2 / 2 (Cody and Waite), the Taylor polynomial of degree
// 13 of exp(r) (error below 2e-17 relative) times 2^n built in the exponent
// bits. 0 below -708, where exp(x) leaves the normal range; lanes with x > 0
// are not used. No division, unlike Eigen's exp: the pipelined forward pass
// computes N of these per frame.
inline __m256d exp_nonpositive(__m256d x) {
  constexpr double kShift = 6755399441055744.0;  // 1.5 * 2^52: rounds to an integer
  const __m256d t = _mm256_fmadd_pd(x, _mm256_set1_pd(1.4426950408889634), _mm256_set1_pd(kShift));
  const __m256d n = _mm256_sub_pd(t, _mm256_set1_pd(kShift));
  __m256d r = _mm256_fnmadd_pd(n, _mm256_set1_pd(6.93147180369123816490e-01), x);
  r = _mm256_fnmadd_pd(n, _mm256_set1_pd(1.90821492927058770002e-10), r);
  constexpr double c[14] = {1.0,
                            1.0,
                            1.0 / 2.0,
                            1.0 / 6.0,
                            1.0 / 24.0,
                            1.0 / 120.0,
                            1.0 / 720.0,
                            1.0 / 5040.0,
                            1.0 / 40320.0,
                            1.0 / 362880.0,
                            1.0 / 3628800.0,
                            1.0 / 39916800.0,
                            1.0 / 479001600.0,
                            1.0 / 6227020800.0};
  __m256d p = _mm256_set1_pd(c[13]);
  for (int k = 12; k >= 0; --k) p = _mm256_fmadd_pd(p, r, _mm256_set1_pd(c[k]));
  // 2^n: n sits in the low bits of t's significand.
  const __m256i e = _mm256_add_epi64(_mm256_slli_epi64(_mm256_castpd_si256(t), 52),
                                     _mm256_set1_epi64x(0x3ff0000000000000LL));
  const __m256d y = _mm256_mul_pd(p, _mm256_castsi256_pd(e));
  return _mm256_and_pd(y, _mm256_cmp_pd(x, _mm256_set1_pd(-708.0), _CMP_GE_OQ));
}

// log(x) for positive normal x: x = 2^k m with m in [sqrt(1/2), sqrt(2)),
// log m = 2 atanh(s), s = (m - 1) / (m + 1), |s| <= 0.172, by its series to
// s^23 (the series' truncation below 1e-18 relative; the roundings leave a
// few ulp), plus k ln 2 in two parts. Meaningless for 0, negative, inf and
// NaN lanes: the callers pass sums in [1, 3].
inline __m256d log_positive(__m256d x) {
  const __m256i bits = _mm256_castpd_si256(x);
  const __m256i exponent = _mm256_srli_epi64(bits, 52);  // biased; x > 0
  __m256d m = _mm256_castsi256_pd(
      _mm256_or_si256(_mm256_and_si256(bits, _mm256_set1_epi64x(0x000fffffffffffffLL)),
                      _mm256_set1_epi64x(0x3ff0000000000000LL)));  // in [1, 2)
  // k as a double: the biased exponent in the low bits of 2^52, less 2^52 + 1023.
  __m256d k = _mm256_sub_pd(
      _mm256_castsi256_pd(_mm256_or_si256(exponent, _mm256_set1_epi64x(0x4330000000000000LL))),
      _mm256_set1_pd(4503599627370496.0 + 1023.0));
  const __m256d high = _mm256_cmp_pd(m, _mm256_set1_pd(1.4142135623730951), _CMP_GT_OQ);
  m = _mm256_blendv_pd(m, _mm256_mul_pd(m, _mm256_set1_pd(0.5)), high);
  k = _mm256_add_pd(k, _mm256_and_pd(high, _mm256_set1_pd(1.0)));
  const __m256d one = _mm256_set1_pd(1.0);
  const __m256d s = _mm256_div_pd(_mm256_sub_pd(m, one), _mm256_add_pd(m, one));
  const __m256d s2 = _mm256_mul_pd(s, s);
  __m256d p = _mm256_set1_pd(1.0 / 23.0);
  for (int n = 10; n >= 0; --n) p = _mm256_fmadd_pd(p, s2, _mm256_set1_pd(1.0 / (2 * n + 1)));
  const __m256d log_m = _mm256_mul_pd(_mm256_add_pd(s, s), p);
  // ln 2 in two parts (fdlibm's): the first has its low 32 bits zero, so k
  // times it is exact.
  const __m256d hi = _mm256_mul_pd(k, _mm256_set1_pd(6.93147180369123816490e-01));
  const __m256d lo = _mm256_fmadd_pd(k, _mm256_set1_pd(1.90821492927058770002e-10), log_m);
  return _mm256_add_pd(hi, lo);
}

// log(e^a + e^b + e^c) lane by lane as log_sum_exp3: -inf where all three
// are. For numbers and -inf, as the recursions' terms are (log-densities of
// checked, finite frames and logs of probabilities); unlike the scalar
// version it does not carry a NaN through.
// Also gives each term's share e^a / (e^a + e^b + e^c) (0 where all three
// are -inf). Three = false: c is -inf in every lane (a model without
// skips) and is not read; the results are the same bits, one exponential
// fewer (max(b, -inf) is b, e^(-inf - m) is 0, and adding 0 is exact).
template <bool Three = true>
inline __m256d log_sum_exp3(__m256d a, __m256d b, __m256d c, __m256d* wa, __m256d* wb,
                            __m256d* wc) {
  const __m256d m = Three ? _mm256_max_pd(a, _mm256_max_pd(b, c)) : _mm256_max_pd(a, b);
  // exp_nonpositive gives 0 for -inf - m and for NaN (-inf - -inf).
  const __m256d ea = exp_nonpositive(_mm256_sub_pd(a, m));
  const __m256d eb = exp_nonpositive(_mm256_sub_pd(b, m));
  const __m256d ec = Three ? exp_nonpositive(_mm256_sub_pd(c, m)) : _mm256_setzero_pd();
  const __m256d s = Three ? _mm256_add_pd(_mm256_add_pd(ea, eb), ec) : _mm256_add_pd(ea, eb);
  const __m256d none = _mm256_cmp_pd(m, _mm256_set1_pd(kNegInf), _CMP_EQ_OQ);
  // s is in [1, 3] where m is finite; 1 stands in elsewhere.
  const __m256d safe = _mm256_blendv_pd(s, _mm256_set1_pd(1.0), none);
  const __m256d r = _mm256_div_pd(_mm256_set1_pd(1.0), safe);
  *wa = _mm256_mul_pd(ea, r);
  *wb = _mm256_mul_pd(eb, r);
  *wc = _mm256_mul_pd(ec, r);
  return _mm256_blendv_pd(_mm256_add_pd(m, log_positive(safe)), m, none);
}

// Without the shares (their division is dead code once inlined).
template <bool Three = true>
inline __m256d log_sum_exp3(__m256d a, __m256d b, __m256d c) {
  __m256d wa, wb, wc;
  return log_sum_exp3<Three>(a, b, c, &wa, &wb, &wc);
}

// The largest of the four lanes.
inline double lane_max(__m256d v) {
  const __m128d lo = _mm256_castpd256_pd128(v), hi = _mm256_extractf128_pd(v, 1);
  const __m128d m = _mm_max_pd(lo, hi);
  return _mm_cvtsd_f64(_mm_max_sd(m, _mm_unpackhi_pd(m, m)));
}

// The 4 x 4 block of rows r[0..3] transposed into c[0..3].
inline void transpose4(const __m256d* r, __m256d* c) {
  const __m256d t0 = _mm256_unpacklo_pd(r[0], r[1]), t1 = _mm256_unpackhi_pd(r[0], r[1]);
  const __m256d t2 = _mm256_unpacklo_pd(r[2], r[3]), t3 = _mm256_unpackhi_pd(r[2], r[3]);
  c[0] = _mm256_permute2f128_pd(t0, t2, 0x20);
  c[1] = _mm256_permute2f128_pd(t1, t3, 0x20);
  c[2] = _mm256_permute2f128_pd(t0, t2, 0x31);
  c[3] = _mm256_permute2f128_pd(t1, t3, 0x31);
}

}  // namespace

void Worker::scale_packet(const double* lt, Index ls, double* eb, double* mt, double* at) {
  // The largest log-density and its first state as in scale_tile.
  const Index N = m_->N, Np = m_->Np;
  __m256d vmx = _mm256_loadu_pd(lt), best = _mm256_setzero_pd();
  for (Index j = 1; j < N; ++j) {
    const __m256d v = _mm256_loadu_pd(lt + j * ls);
    best = _mm256_blendv_pd(best, _mm256_set1_pd(static_cast<double>(j)),
                            _mm256_cmp_pd(v, vmx, _CMP_GT_OQ));
    vmx = _mm256_max_pd(v, vmx);
  }
  _mm256_storeu_pd(mt, vmx);
  _mm256_storeu_pd(at, best);
  // Four states at a time, transposed to rows of frames.
  for (Index g = 0; g < Np; g += 4) {
    __m256d ex[4], rows[4];
    for (Index r = 0; r < 4; ++r)
      ex[r] = g + r < N ? exp_nonpositive(_mm256_sub_pd(_mm256_loadu_pd(lt + (g + r) * ls), vmx))
                        : _mm256_setzero_pd();
    transpose4(ex, rows);
    for (Index f = 0; f < 4; ++f) _mm256_storeu_pd(eb + f * Np + g, rows[f]);
  }
}

double Worker::offset_emissions(const double* lt, Index ls, Index hi, double* e) {
  const Index Np = m_->Np, n = hi + 1;
  for (Index j = n; j < Np; ++j) e[j] = 0.0;
  double* w = exp_work_.data();  // N rounded up to kExpPacket
  for (Index j = 0; j < n; ++j) w[j] = lt[j * ls];
  double mx = w[0];
  for (Index j = 1; j < n; ++j) mx = std::max(mx, w[j]);
  const __m256d vmx = _mm256_set1_pd(mx);
  for (Index j = 0; j < n; j += 4)
    _mm256_storeu_pd(w + j, exp_nonpositive(_mm256_sub_pd(_mm256_loadu_pd(w + j), vmx)));
  std::copy(w, w + n, e);
  return mx;
}

template <int NP, bool Skip>
bool Worker::forward_pipelined(Index T, double* ll) {
  constexpr Index Np = NP * kStatePacket;
  constexpr Index kRows = kPipelineRing * kLanes;  // frames in the ring
  const Index N = m_->N;
  __m256d fs[NP], fn[NP], fk[NP], idx[NP];
#pragma GCC unroll 8
  for (int q = 0; q < NP; ++q) {
    fs[q] = _mm256_loadu_pd(m_->fstay.data() + 4 * q);
    fn[q] = _mm256_loadu_pd(m_->fnext.data() + 4 * q);
    fk[q] = _mm256_loadu_pd(m_->fskip.data() + 4 * q);
    const double j = 4.0 * q;
    idx[q] = _mm256_setr_pd(j, j + 1.0, j + 2.0, j + 3.0);
  }
  // Packet P of frames [4P, 4P + 4): its log-densities (slot P mod the ring,
  // state j, frame f at lt2_[slot*N*4 + j*4 + f]), scaled emissions (frame t
  // at eb2_[(t mod kRows)*Np]), largest log-density and its state.
  auto packet = [&](Index P) {
    const Index t = P * kLanes, slot = P % kPipelineRing;
    double* lt = lt2_.data() + slot * N * kLanes;
    emit_packet_(*m_, xs_.data() + t, tp_, 0, lt, kLanes);
    const Index row = slot * kLanes;
    scale_packet(lt, kLanes, eb2_.data() + row * Np, mt2_.data() + row, at2_.data() + row);
  };
  const Index packets = (T + kLanes - 1) / kLanes;
  for (Index P = 0; P < std::min(packets, kPipelineLead); ++P) packet(P);
  // u: the unnormalised alpha of the previous frame, whose sum S (the scale
  // c of that frame) is computed beside the next step's prediction: frame t
  // is normalised by S_{t-1} instead of its own sum, which takes the sum
  // and its reciprocal off the recursion's critical path. Row t sums to
  // S_t = c_t; its scale factor is c'_t = S_{t-1} (c'_0 = 1). A state's
  // value before the division, (prev A)_j B_j, below kWeakValue makes a
  // weak node (backward_scaled); the states a path can occupy are
  // [0, reachable(t)].
  const __m256d zero = _mm256_setzero_pd();
  const __m256d weak_value = _mm256_set1_pd(kWeakValue);
  __m256d u[NP];
#pragma GCC unroll 8
  for (int q = 0; q < NP; ++q) u[q] = zero;
  LogScaleSum total;
  first_weak_ = T;
  erow_scaled_ = true;
  for (Index t = 0; t < T; ++t) {
    // The log-densities kPipelineLead packets ahead: work that does not
    // wait for the recursion.
    if (t % kLanes == 0 && t / kLanes + kPipelineLead < packets) packet(t / kLanes + kPipelineLead);
    const Index row = t % kRows;
    // The predicted mass P(u) (prev A); the first frame starts in state 0.
    __m256d p[NP];
    double scale = 1.0;  // c'_t
    if (t == 0) {
      p[0] = _mm256_setr_pd(1.0, 0.0, 0.0, 0.0);
#pragma GCC unroll 8
      for (int q = 1; q < NP; ++q) p[q] = zero;
    } else {
      __m256d sum = u[0];
#pragma GCC unroll 8
      for (int q = 1; q < NP; ++q) sum = _mm256_add_pd(sum, u[q]);
      scale = pair_sum(sum);
#pragma GCC unroll 8
      for (int q = 0; q < NP; ++q) {
        const __m256d below = q > 0 ? u[q - 1] : zero;
        p[q] = _mm256_fmadd_pd(from_previous1(u[q], below), fn[q], _mm256_mul_pd(u[q], fs[q]));
        if (Skip) p[q] = _mm256_fmadd_pd(from_previous2(u[q], below), fk[q], p[q]);
      }
      if (!(scale >= kMinScale) || !std::isfinite(scale)) return false;
    }
    const Index hi = m_->reachable(t);
    const __m256d vhi = _mm256_set1_pd(static_cast<double>(hi));
    const Index best = static_cast<Index>(at2_[row]);
    __m256d e[NP];
    double offset;
    if (best <= hi) {
      offset = mt2_[row];
      const double* eb = eb2_.data() + row * Np;
#pragma GCC unroll 8
      for (int q = 0; q < NP; ++q) e[q] = _mm256_loadu_pd(eb + 4 * q);
      if (hi < N - 1) {
#pragma GCC unroll 8
        for (int q = 0; q < NP; ++q)
          e[q] = _mm256_and_pd(e[q], _mm256_cmp_pd(idx[q], vhi, _CMP_LE_OQ));
      }
    } else {
      alignas(32) double ev[Np];
      const double* lt = lt2_.data() + (t / kLanes % kPipelineRing) * N * kLanes + t % kLanes;
      offset = offset_emissions(lt, kLanes, hi, ev);
#pragma GCC unroll 8
      for (int q = 0; q < NP; ++q) e[q] = _mm256_load_pd(ev + 4 * q);
    }
    const double r = 1.0 / scale;
    const __m256d vr = _mm256_set1_pd(r);
    __m256d weak = zero;
#pragma GCC unroll 8
    for (int q = 0; q < NP; ++q) {
      const __m256d v = _mm256_mul_pd(p[q], e[q]);
      weak = _mm256_or_pd(weak, _mm256_and_pd(_mm256_cmp_pd(v, weak_value, _CMP_NGE_UQ),
                                              _mm256_cmp_pd(idx[q], vhi, _CMP_LE_OQ)));
      u[q] = _mm256_mul_pd(v, vr);
    }
    if (first_weak_ == T && _mm256_movemask_pd(weak) != 0) first_weak_ = t;
    // B / c'_t: what the backward step multiplies beta by.
    double* er = erow(t);
    double* ar = arow(t);
#pragma GCC unroll 8
    for (int q = 0; q < NP; ++q) {
      _mm256_storeu_pd(er + 4 * q, _mm256_mul_pd(e[q], vr));
      _mm256_storeu_pd(ar + 4 * q, u[q]);
    }
    inv_c_[t] = r;
    total.add(offset, scale);
  }
  __m256d sum = u[0];
#pragma GCC unroll 8
  for (int q = 1; q < NP; ++q) sum = _mm256_add_pd(sum, u[q]);
  const double s = pair_sum(sum);
  if (!(s >= kMinScale) || !std::isfinite(s)) return false;
  total.add(0.0, s);
  last_inv_sum_ = 1.0 / s;
  const double* last = arow(T - 1);
  const double fin = last[N - 1] * last_inv_sum_;  // the last state's normalised alpha
  if (m_->end && !(fin >= kMinScale)) return false;
  *ll = total.value() + (m_->end ? std::log(fin) : 0.0);
  return true;
}

template <int NP, bool Skip>
bool Worker::backward_pipelined(Index T, bool acc, double* gamma_out) {
  constexpr Index Np = NP * kStatePacket;
  const Index N = m_->N;
  __m256d st[NP], nx[NP], sk[NP], beta[NP], idx[NP];
  const __m256d zero = _mm256_setzero_pd();
  const __m256d negligible = _mm256_set1_pd(kNegligiblePosterior);
#pragma GCC unroll 8
  for (int q = 0; q < NP; ++q) {
    st[q] = _mm256_loadu_pd(m_->bstay.data() + 4 * q);
    nx[q] = _mm256_loadu_pd(m_->bnext.data() + 4 * q);
    sk[q] = _mm256_loadu_pd(m_->bskip.data() + 4 * q);
    const double j = 4.0 * q;
    idx[q] = _mm256_setr_pd(j, j + 1.0, j + 2.0, j + 3.0);
  }
  // The weak nodes' share (backward_scaled), by lane: frame t's values a
  // below kWeakValue / c'_t among the states a path can occupy, times beta.
  __m256d weak = zero;
  auto add_weak = [&](Index t, const double* a) {
    if (t < first_weak_) return;
    const __m256d thr = _mm256_set1_pd(kWeakValue * inv_c_[t]);
    const __m256d vhi = _mm256_set1_pd(static_cast<double>(m_->reachable(t)));
#pragma GCC unroll 8
    for (int q = 0; q < NP; ++q) {
      const __m256d w = _mm256_and_pd(_mm256_cmp_pd(_mm256_loadu_pd(a + 4 * q), thr, _CMP_LT_OQ),
                                      _mm256_cmp_pd(idx[q], vhi, _CMP_LE_OQ));
      weak = _mm256_add_pd(weak, _mm256_and_pd(w, _mm256_mul_pd(beta[q], thr)));
    }
  };
  // Rows of alpha sum to their frame's scale (see forward_pipelined); erow
  // holds B / c'.
  const double* last = arow(T - 1);
  trans_.assign(static_cast<size_t>(3 * Np), 0.0);
  double* g = gamma_.data();
  {
    double* bt = beta_.data();
    for (Index j = 0; j < Np; ++j)
      bt[j] = j >= N ? 0.0 : (m_->end ? (j == N - 1 ? 1.0 / last[j] : 0.0) : last_inv_sum_);
    for (Index j = 0; j < Np; ++j) g[j] = last[j] * bt[j];
    if (!visit(T - 1, g, acc, gamma_out)) return false;
#pragma GCC unroll 8
    for (int q = 0; q < NP; ++q) beta[q] = _mm256_loadu_pd(bt + 4 * q);
  }
  add_weak(T - 1, last);
  // The kept posteriors (zero where negligible) of the last kLanes frames,
  // frame t in row t mod kLanes (zero beyond T): every packet of frames
  // [t, t + kLanes), t a multiple of kLanes, goes transposed into g_ by
  // state, with each state's span of packets holding kept posteriors (what
  // finish_posteriors finds from gf_): the lowest and one past the highest
  // frame of those packets, by state (end 0: none yet).
  alignas(32) double rows[kLanes][Np] = {};
  __m256d span_begin[NP], span_end[NP];
#pragma GCC unroll 8
  for (int q = 0; q < NP; ++q) span_begin[q] = span_end[q] = zero;
  if (acc)
    for (Index j = 0; j < Np; ++j)
      rows[(T - 1) % kLanes][j] = g[j] > kNegligiblePosterior ? g[j] : 0.0;
  auto flush = [&](Index t) {
    const __m256d vt = _mm256_set1_pd(static_cast<double>(t));
    const __m256d vend = _mm256_set1_pd(static_cast<double>(t + kLanes));
#pragma GCC unroll 8
    for (int q = 0; q < NP; ++q) {
      __m256d r[4], c[4];
      for (int f = 0; f < 4; ++f) r[f] = _mm256_load_pd(rows[f] + 4 * q);
      const __m256d kept =
          _mm256_or_pd(_mm256_or_pd(_mm256_cmp_pd(r[0], zero, _CMP_NEQ_UQ),
                                    _mm256_cmp_pd(r[1], zero, _CMP_NEQ_UQ)),
                       _mm256_or_pd(_mm256_cmp_pd(r[2], zero, _CMP_NEQ_UQ),
                                    _mm256_cmp_pd(r[3], zero, _CMP_NEQ_UQ)));
      const __m256d first = _mm256_and_pd(kept, _mm256_cmp_pd(span_end[q], zero, _CMP_EQ_OQ));
      span_end[q] = _mm256_blendv_pd(span_end[q], vend, first);
      span_begin[q] = _mm256_blendv_pd(span_begin[q], vt, kept);
      transpose4(r, c);
      for (int k = 0; k < 4; ++k) {
        if (4 * q + k >= N) break;
        _mm256_storeu_pd(g_.data() + (4 * q + k) * tp_ + t, c[k]);
      }
    }
  };
  if (acc && (T - 1) % kLanes == 0) flush(T - 1);
  for (Index t = T - 2; t >= 0; --t) {
    double* e = erow(t + 1);
    const double* a = arow(t);
    __m256d tmp[NP];
#pragma GCC unroll 8
    for (int q = 0; q < NP; ++q) tmp[q] = _mm256_mul_pd(_mm256_loadu_pd(e + 4 * q), beta[q]);
    // B beta / c' replaces B / c' in row t + 1 (read by no later step) for
    // the expected transition counts, summed after the recursion.
    if (acc)
#pragma GCC unroll 8
      for (int q = 0; q < NP; ++q) _mm256_storeu_pd(e + 4 * q, tmp[q]);
    __m256d gs = zero, gq[NP];
#pragma GCC unroll 8
    for (int q = 0; q < NP; ++q) {
      const __m256d above = q + 1 < NP ? tmp[q + 1] : zero;
      const __m256d bs = _mm256_mul_pd(st[q], tmp[q]);
      const __m256d bn = _mm256_mul_pd(nx[q], from_next1(tmp[q], above));
      beta[q] = _mm256_add_pd(bs, bn);
      if (Skip)  // without skips bk = 0: the same sums
        beta[q] = _mm256_add_pd(beta[q], _mm256_mul_pd(sk[q], from_next2(tmp[q], above)));
      gq[q] = _mm256_mul_pd(_mm256_loadu_pd(a + 4 * q), beta[q]);
      gs = _mm256_add_pd(gs, gq[q]);
    }
    // visit(): the posteriors sum to one, kept for the M-step sums.
    const double sum = pair_sum(gs);
    if (!(std::abs(sum - 1.0) <= kPosteriorSumTolerance)) return false;
    add_weak(t, a);
    if (acc) {
      double* row = rows[t % kLanes];
#pragma GCC unroll 8
      for (int q = 0; q < NP; ++q)
        _mm256_store_pd(row + 4 * q,
                        _mm256_and_pd(gq[q], _mm256_cmp_pd(gq[q], negligible, _CMP_GT_OQ)));
      if (t % kLanes == 0) flush(t);
    }
    if (gamma_out) {
#pragma GCC unroll 8
      for (int q = 0; q < NP; ++q) _mm256_storeu_pd(g + 4 * q, gq[q]);
      std::copy(g, g + N, gamma_out + t * N);
    }
  }
  if (!(pair_sum(weak) <= kMaxWeakShare)) return false;
  if (acc) {
    // The expected transition counts sum_t alpha_t(i) a(i, .) B beta_t+1 / c',
    // over t from T - 2 down to 0 as the recursion visits them.
    __m256d ts[NP], tn[NP], tk[NP];
#pragma GCC unroll 8
    for (int q = 0; q < NP; ++q) ts[q] = tn[q] = tk[q] = zero;
    for (Index t = T - 2; t >= 0; --t) {
      const double* bb = erow(t + 1);
      const double* a = arow(t);
      __m256d tmp[NP];
#pragma GCC unroll 8
      for (int q = 0; q < NP; ++q) tmp[q] = _mm256_loadu_pd(bb + 4 * q);
#pragma GCC unroll 8
      for (int q = 0; q < NP; ++q) {
        const __m256d above = q + 1 < NP ? tmp[q + 1] : zero;
        const __m256d ap = _mm256_loadu_pd(a + 4 * q);
        ts[q] = _mm256_fmadd_pd(ap, _mm256_mul_pd(st[q], tmp[q]), ts[q]);
        tn[q] = _mm256_fmadd_pd(ap, _mm256_mul_pd(nx[q], from_next1(tmp[q], above)), tn[q]);
        if (Skip)
          tk[q] = _mm256_fmadd_pd(ap, _mm256_mul_pd(sk[q], from_next2(tmp[q], above)), tk[q]);
      }
    }
    double* tr = trans_.data();
#pragma GCC unroll 8
    for (int q = 0; q < NP; ++q) {
      _mm256_storeu_pd(tr + 4 * q, ts[q]);
      _mm256_storeu_pd(tr + Np + 4 * q, tn[q]);
      _mm256_storeu_pd(tr + 2 * Np + 4 * q, tk[q]);
    }
    alignas(32) double sb[Np], se[Np];
#pragma GCC unroll 8
    for (int q = 0; q < NP; ++q) {
      _mm256_store_pd(sb + 4 * q, span_begin[q]);
      _mm256_store_pd(se + 4 * q, span_end[q]);
    }
    for (Index j = 0; j < N; ++j)
      span_[j] = se[j] == 0.0 ? Span{0, 0}
                              : Span{static_cast<Index>(sb[j]), static_cast<Index>(se[j])};
    spans_ready_ = true;
  }
  return true;
}
#endif  // RPDHMM_HMM_PIPELINED

// One log-space forward step (state j's log b at e[j * es]).
void Worker::log_step(const double* prev, const double* e, Index es, double* cur) const {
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
    cur[j] = e[j * es] + log_sum_exp3(a, b, c);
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

// Log-space forward pass keeping two rows, each less its maximum (the values
// of one frame: their sums keep their precision whatever |log P|).
double Worker::forward_log_streaming(const double* x, Index stride, Index T) {
#ifdef RPDHMM_HMM_PIPELINED
  if (pipelined_packets() > 0)
    return with_packets([&](auto np, auto skip) {
      return forward_log_streaming_packets<decltype(np)::value, decltype(skip)::value>(x, stride,
                                                                                     T);
    });
#endif
  const size_t R = static_cast<size_t>(m_->Np + kRowPad);
  row_a_.assign(R, 0.0);
  row_b_.assign(R, 0.0);
  double* prev = nullptr;
  double* cur = row_a_.data();
  const Index N = m_->N;
  double total = 0.0;  // the rows' maxima, taken off them
  for (Index t0 = 0; t0 < T; t0 += kTile) {
    const Index c = std::min(kTile, T - t0);
    emission_tile(x + t0 * stride, stride, c);
    for (Index k = 0; k < c; ++k) {
      log_step(prev, lt_.data() + k, kTile, cur);
      const double mx = *std::max_element(cur, cur + N);
      if (mx == kNegInf) return kNegInf;  // no admissible path
      for (Index j = 0; j < N; ++j) cur[j] -= mx;
      total += mx;
      prev = cur;
      cur = (cur == row_a_.data()) ? row_b_.data() : row_a_.data();
    }
  }
  return total + final_log_likelihood(prev, true);
}

// Scaled forward over the sequence in xs_, storing every alpha in a_ and the
// scaled emissions B in e_; the log-densities of each tile of frames are
// computed just before the recursion reads them.
bool Worker::forward_scaled(Index T, double* ll) {
#ifdef RPDHMM_HMM_PIPELINED
  if (pipelined_packets() > 0)
    return with_packets([&](auto np, auto skip) {
      return forward_pipelined<decltype(np)::value, decltype(skip)::value>(T, ll);
    });
#endif
  const Index N = m_->N;
  LogScaleSum total;
  first_weak_ = T;
  erow_scaled_ = false;
  last_inv_sum_ = 1.0;  // the normalised alphas sum to one
  for (Index t0 = 0; t0 < T; t0 += kTile) {
    const Index c = std::min(kTile, T - t0);
    const Index n = round_up(c, kLanes);
    emit_(*m_, xs_.data() + t0, tp_, n, lt_.data(), kTile);
    scale_tile(n);
    for (Index k = 0; k < c; ++k) {
      const Index t = t0 + k;
      double offset = 0.0;
      const double s = scaled_step(t ? arow(t - 1) : nullptr, k, m_->reachable(t), erow(t),
                                   arow(t), &offset);
      if (s == 0.0) return false;
      if (step_weak_ && first_weak_ == T) first_weak_ = t;
      inv_c_[t] = 1.0 / s;
      total.add(offset, s);
    }
  }
  const double* last = arow(T - 1);
  if (m_->end && !(last[N - 1] >= kMinScale)) return false;
  *ll = total.value() + final_log_likelihood(last, false);
  return true;
}

// Frame t's posteriors into gf_ (frame-major, zero where negligible, which the
// M-step sums leave out).
void Worker::keep(Index t, const double* gamma) {
  using Q = Eigen::Array<double, kStatePacket, 1>;
  const Index Np = m_->Np;
  double* row = gf_.data() + t * Np;
  for (Index p = 0; p < Np; p += kStatePacket) {
    const Q w = Eigen::Map<const Q>(gamma + p);
    Eigen::Map<Q>(row + p) = (w > kNegligiblePosterior).select(w, Q::Zero());
  }
}

// Each state's span of frames with kept posteriors, and the posteriors of its
// span (rounded out to packets of frames, zero beyond T) by state into g_.
void Worker::finish_posteriors(Index T) {
  const Index N = m_->N, Np = m_->Np;
  const double* gf = gf_.data();
  for (Index j = 0; j < N; ++j) {
    Span& s = span_[j];
    Index b = 0, e = T;
    while (b < T && gf[b * Np + j] == 0.0) ++b;
    if (b == T) {
      s = {0, 0};
      continue;
    }
    while (gf[(e - 1) * Np + j] == 0.0) --e;
    s.begin = b / kLanes * kLanes;
    s.end = round_up(e, kLanes);
    double* g = g_.data() + j * tp_;
    for (Index t = s.begin; t < s.end; ++t) g[t] = t < T ? gf[t * Np + j] : 0.0;
  }
}

// The M-step sums of the sequence (features in xs_, posteriors in g_) added to
// stats: per state, the Gram kernel over the packets that hold its span.
void Worker::accumulate(Index T, Stats& stats) {
  const Index N = m_->N;
  if (!spans_ready_) finish_posteriors(T);
  spans_ready_ = false;
  for (Index i = 0; i < N; ++i)
    for (Index k = 0; k < 3; ++k) stats.trans(i, k) += trans_[k * m_->Np + i];
  for (Index j = 0; j < N; ++j) {
    const Span s = span_[j];
    if (s.begin == s.end) continue;
    acc_(*m_, j, xs_.data(), tp_, g_.data() + j * tp_, s.begin, s.end, stats);
  }
}

bool Worker::visit(Index t, const double* gamma, bool acc, double* gamma_out) {
  using Q = Eigen::Array<double, kStatePacket, 1>;
  const Index N = m_->N;
  Q q = Q::Zero();  // gamma is zero from N to Np
  for (Index p = 0; p < m_->Np; p += kStatePacket) q += Eigen::Map<const Q>(gamma + p);
  const double sum = (q[0] + q[1]) + (q[2] + q[3]);
  if (!(std::abs(sum - 1.0) <= kPosteriorSumTolerance)) return false;
  if (acc) keep(t, gamma);
  if (gamma_out) std::copy(gamma, gamma + N, gamma_out + t * N);
  return true;
}

// The weak nodes. The scaled forward value of a state j at frame t is exact
// to rounding unless the product (prev A)_j B_j, or B_j itself, fell below
// the normal range somewhere on the way; a value v_t(j) = c_t alpha_t(j)
// below kWeakValue is treated as possibly wrong by up to kWeakValue, in the
// share of the likelihood of frame t's normalisation: kWeakValue / c_t. What
// such an error could change in the likelihood is that share times the
// node's scaled backward value beta_t(j) (its posterior per unit of alpha).
// The backward values are exact where they matter: a B_{t+1}(k) that
// underflowed makes the node (t+1, k) weak in turn, and every state a path
// can occupy has its B (scaled_step). So when the sum over the weak nodes of
// kWeakValue / c_t * beta_t(j) stays below kMaxWeakShare, the scaled result
// stands; else (a path that lost its mass in the forward pass would have
// come to dominate: an outlier, data far from the model) log space decides.
// A beta that overflows makes the sum infinite, a NaN makes it fail.
// backward_scaled's bound alone: the scaled backward values from the last
// frame down to the first frame with a weak node, and the weak nodes' share.
double Worker::weak_share(Index T) {
  using Q = Eigen::Array<double, kStatePacket, 1>;
  using QMap = Eigen::Map<const Q>;
  const Index N = m_->N, Np = m_->Np;
  if (first_weak_ == T) return 0.0;
  double* beta = beta_.data();
  double* tmp = tmp_.data();  // Np + kStatePacket, zero beyond Np
  const double* st = m_->bstay.data();
  const double* nx = m_->bnext.data();
  const double* sk = m_->bskip.data();
  const double* last = arow(T - 1);
  Q weak = Q::Zero();
  std::fill(tmp_.begin(), tmp_.end(), 0.0);
  for (Index j = 0; j < Np; ++j)
    beta[j] = j >= N ? 0.0 : (m_->end ? (j == N - 1 ? 1.0 / last[j] : 0.0) : last_inv_sum_);
  add_weak(T - 1, last, beta, weak);
  for (Index t = T - 2; t >= first_weak_; --t) {
    const double* e = erow(t + 1);
    const double ic = erow_scaled_ ? 1.0 : inv_c_[t + 1];
    for (Index p = 0; p < Np; p += kStatePacket)
      Eigen::Map<Q>(tmp + p) = QMap(e + p) * QMap(beta + p) * ic;
    for (Index p = 0; p < Np; p += kStatePacket)
      Eigen::Map<Q>(beta + p) = QMap(st + p) * QMap(tmp + p) + QMap(nx + p) * QMap(tmp + p + 1) +
                                QMap(sk + p) * QMap(tmp + p + 2);
    add_weak(t, arow(t), beta, weak);
  }
  return (weak[0] + weak[1]) + (weak[2] + weak[3]);
}

// Adds frame t's weak nodes (alpha at a, scaled backward values at beta) to
// the lane sums `weak` (see backward_scaled).
void Worker::add_weak(Index t, const double* a, const double* beta,
                      Eigen::Array<double, kStatePacket, 1>& weak) const {
  using Q = Eigen::Array<double, kStatePacket, 1>;
  using QMap = Eigen::Map<const Q>;
  if (t < first_weak_) return;
  const double thr = kWeakValue * inv_c_[t];
  const Index hi = m_->reachable(t);
  for (Index p = 0; p <= hi; p += kStatePacket) {
    const auto w = (QMap(a + p) < thr) && (lane_ + static_cast<double>(p) <= static_cast<double>(hi));
    weak += w.select(QMap(beta + p) * thr, Q::Zero());
  }
}

bool Worker::backward_scaled(Index T, bool acc, double* gamma_out) {
#ifdef RPDHMM_HMM_PIPELINED
  if (pipelined_packets() > 0)
    return with_packets([&](auto np, auto skip) {
      return backward_pipelined<decltype(np)::value, decltype(skip)::value>(T, acc, gamma_out);
    });
#endif
  using Q = Eigen::Array<double, kStatePacket, 1>;
  using QMap = Eigen::Map<const Q>;
  const Index N = m_->N, Np = m_->Np;
  double* beta = beta_.data();
  double* tmp = tmp_.data();  // Np + kStatePacket, zero beyond Np
  double* g = gamma_.data();
  const double* st = m_->bstay.data();
  const double* nx = m_->bnext.data();
  const double* sk = m_->bskip.data();
  const double* last = arow(T - 1);
  trans_.assign(static_cast<size_t>(3 * Np), 0.0);
  double* ts = trans_.data();
  double* tn = ts + Np;
  double* tk = tn + Np;
  Q weak = Q::Zero();  // the sum over the weak nodes, by lane
  std::fill(tmp_.begin(), tmp_.end(), 0.0);
  for (Index j = 0; j < Np; ++j)
    beta[j] = j >= N ? 0.0 : (m_->end ? (j == N - 1 ? 1.0 / last[j] : 0.0) : 1.0);
  for (Index j = 0; j < Np; ++j) g[j] = last[j] * beta[j];
  if (!visit(T - 1, g, acc, gamma_out)) return false;
  add_weak(T - 1, last, beta, weak);
  for (Index t = T - 2; t >= 0; --t) {
    const double* e = erow(t + 1);
    const double* a = arow(t);
    const double ic = inv_c_[t + 1];
    for (Index p = 0; p < Np; p += kStatePacket)
      Eigen::Map<Q>(tmp + p) = QMap(e + p) * QMap(beta + p) * ic;
    for (Index p = 0; p < Np; p += kStatePacket) {
      const Q bs = QMap(st + p) * QMap(tmp + p);
      const Q bn = QMap(nx + p) * QMap(tmp + p + 1);
      const Q bk = QMap(sk + p) * QMap(tmp + p + 2);
      const Q ap = QMap(a + p);
      if (acc) {
        Eigen::Map<Q>(ts + p) += ap * bs;
        Eigen::Map<Q>(tn + p) += ap * bn;
        Eigen::Map<Q>(tk + p) += ap * bk;
      }
      const Q b = bs + bn + bk;
      Eigen::Map<Q>(beta + p) = b;
      Eigen::Map<Q>(g + p) = ap * b;
    }
    if (!visit(t, g, acc, gamma_out)) return false;
    add_weak(t, a, beta, weak);
  }
  const double share = (weak[0] + weak[1]) + (weak[2] + weak[3]);
  return share <= kMaxWeakShare;
}

// Log-space forward storing log alpha in a_, each frame's row normalised to
// a log-sum of 0 (its log normaliser n_t in log_scale_); e_ holds log b. The
// values stay those of one frame, whatever the magnitude of the
// log-likelihood, so that the posteriors exp(log alpha + log beta - z) keep
// their precision (unnormalised, log alpha and log beta each carry an
// absolute error of about |log P| eps). Returns the log-likelihood, sum_t n_t
// + z, and z (the last row's final term) in *last.
double Worker::forward_log(Index T, double* last) {
  const Index N = m_->N;
  double total = 0.0;
  for (Index t = 0; t < T; ++t) {
    double* cur = a_.data() + t * N;
    log_step(t ? a_.data() + (t - 1) * N : nullptr, e_.data() + t * N, 1, cur);
    double mx = kNegInf;
    for (Index j = 0; j < N; ++j) mx = std::max(mx, cur[j]);
    if (mx == kNegInf) return kNegInf;  // no admissible path
    double sum = 0.0;
    for (Index j = 0; j < N; ++j) sum += std::exp(cur[j] - mx);
    const double n = mx + std::log(sum);
    for (Index j = 0; j < N; ++j) cur[j] -= n;
    log_scale_[t] = n;
    total += n;
  }
  *last = final_log_likelihood(a_.data() + (T - 1) * N, true);
  if (*last == kNegInf) return kNegInf;
  return total + *last;
}

// The log-space backward pass with the forward pass's normalisers: log beta
// of frame t is normalised by n_{t+1}, and the posteriors are exp(log alpha +
// log beta - z).
void Worker::backward_log(Index T, double z, bool acc, double* gamma_out) {
  const Index N = m_->N;
  double* lb = beta_.data();
  double* tmp = tmp_.data();
  double* g = gamma_.data();
  tmp[N] = tmp[N + 1] = kNegInf;
  const double* la = a_.data() + (T - 1) * N;
  for (Index j = 0; j < N; ++j) lb[j] = m_->end ? (j == N - 1 ? 0.0 : kNegInf) : 0.0;
  for (Index j = 0; j < N; ++j) g[j] = std::exp(la[j] + lb[j] - z);
  visit_log(T - 1, g, acc, gamma_out);
  const Index Np = m_->Np;
  if (acc) trans_.assign(static_cast<size_t>(3 * Np), 0.0);
  double* trans = acc ? trans_.data() : nullptr;
  for (Index t = T - 2; t >= 0; --t) {
    const double* e = e_.data() + (t + 1) * N;
    const double n = log_scale_[t + 1];
    for (Index j = 0; j < N; ++j) tmp[j] = e[j] + lb[j] - n;
    la = a_.data() + t * N;
    for (Index i = 0; i < N; ++i) {
      const double ts = m_->lstay[i] + tmp[i];
      const double tn = m_->lnext[i] + tmp[i + 1];
      const double tk = m_->lskip[i] + tmp[i + 2];
      if (trans) {
        trans[i] += std::exp(la[i] + ts - z);
        trans[Np + i] += std::exp(la[i] + tn - z);
        trans[2 * Np + i] += std::exp(la[i] + tk - z);
      }
      lb[i] = log_sum_exp3(ts, tn, tk);
      g[i] = std::exp(la[i] + lb[i] - z);
    }
    visit_log(t, g, acc, gamma_out);
  }
}

// Frame t's log-space posteriors, divided by their sum: they carry the
// absolute rounding of the frame's log-densities (about |log b| eps), which
// far from the model can reach 1e-5 (|log b| ~ 1e11); the rows sum to one.
void Worker::visit_log(Index t, double* gamma, bool acc, double* gamma_out) {
  const Index N = m_->N;
  double sum = 0.0;
  for (Index j = 0; j < N; ++j) sum += gamma[j];
  if (sum > 0.0 && std::isfinite(sum))
    for (Index j = 0; j < N; ++j) gamma[j] /= sum;
  if (acc) keep(t, gamma);
  if (gamma_out) std::copy(gamma, gamma + m_->N, gamma_out + t * m_->N);
}

#ifdef RPDHMM_HMM_PIPELINED
// One log-space forward step on NP packets of states (log_step): v = log b +
// log-sum-exp of the three ways into each state (two without skips: Skip
// false, the skips' -inf terms left out); prev == nullptr for the first
// frame (state 0). prev[-2] and prev[-1] are read (a row's padding, finite):
// their transitions are -inf.
// The log transitions of Prepared::log_into or log_out (stay, then next,
// then skip, NP kStatePacket each) into registers.
template <int NP>
inline void load_ways(const double* w, __m256d* stay, __m256d* next, __m256d* skip) {
  constexpr Index Np = NP * kStatePacket;
#pragma GCC unroll 8
  for (int q = 0; q < NP; ++q) {
    stay[q] = _mm256_loadu_pd(w + 4 * q);
    next[q] = _mm256_loadu_pd(w + Np + 4 * q);
    skip[q] = _mm256_loadu_pd(w + 2 * Np + 4 * q);
  }
}

// The largest value of NP packets.
template <int NP>
inline double packets_max(const __m256d* v) {
  __m256d m = v[0];
#pragma GCC unroll 8
  for (int q = 1; q < NP; ++q) m = _mm256_max_pd(m, v[q]);
  return lane_max(m);
}

template <int NP, bool Skip>
inline void log_step_packets(const double* prev, const double* e, const __m256d* ls,
                             const __m256d* ln, const __m256d* lk, __m256d* v) {
  if (prev == nullptr) {
    v[0] = _mm256_setr_pd(e[0], kNegInf, kNegInf, kNegInf);
#pragma GCC unroll 8
    for (int q = 1; q < NP; ++q) v[q] = _mm256_set1_pd(kNegInf);
    return;
  }
#pragma GCC unroll 8
  for (int q = 0; q < NP; ++q) {
    const __m256d a = _mm256_add_pd(_mm256_loadu_pd(prev + 4 * q), ls[q]);
    const __m256d b = _mm256_add_pd(_mm256_loadu_pd(prev + 4 * q - 1), ln[q]);
    const __m256d c = Skip ? _mm256_add_pd(_mm256_loadu_pd(prev + 4 * q - 2), lk[q]) : a;
    v[q] = _mm256_add_pd(_mm256_loadu_pd(e + 4 * q), log_sum_exp3<Skip>(a, b, c));
  }
}

bool Worker::log_space_packets(Index T, bool acc, double* gamma_out, double* ll) {
  if (pipelined_packets() == 0) return false;
  // log b by frame into erow, zero from N to Np (those states' log alpha is
  // -inf, and stays so).
  log_densities(T, erow(0), m_->Np + kRowPad, m_->Np);
  *ll = with_packets([&](auto np, auto skip) {
    return log_space_run<decltype(np)::value, decltype(skip)::value>(T, acc, gamma_out);
  });
  return true;
}

template <int NP, bool Skip>
double Worker::log_space_run(Index T, bool acc, double* gamma_out) {
  double last = 0.0;
  const double ll = forward_log_packets<NP, Skip>(T, &last);
  if (ll != kNegInf) backward_log_packets<NP, Skip>(T, last, acc, gamma_out);
  return ll;
}

template <int NP, bool Skip>
double Worker::forward_log_packets(Index T, double* last) {
  __m256d ls[NP], ln[NP], lk[NP];
  load_ways<NP>(m_->log_into.data(), ls, ln, lk);
  double total = 0.0;
  for (Index t = 0; t < T; ++t) {
    __m256d v[NP];
    log_step_packets<NP, Skip>(t ? arow(t - 1) : nullptr, erow(t), ls, ln, lk, v);
    const double mx = packets_max<NP>(v);
    if (mx == kNegInf) return kNegInf;  // no admissible path
    const __m256d vmx = _mm256_set1_pd(mx);
    __m256d sum = exp_nonpositive(_mm256_sub_pd(v[0], vmx));
#pragma GCC unroll 8
    for (int q = 1; q < NP; ++q) sum = _mm256_add_pd(sum, exp_nonpositive(_mm256_sub_pd(v[q], vmx)));
    const double n = mx + std::log(pair_sum(sum));
    const __m256d vn = _mm256_set1_pd(n);
    double* cur = arow(t);
#pragma GCC unroll 8
    for (int q = 0; q < NP; ++q) _mm256_storeu_pd(cur + 4 * q, _mm256_sub_pd(v[q], vn));
    log_scale_[t] = n;
    total += n;
  }
  *last = final_log_likelihood(arow(T - 1), true);
  if (*last == kNegInf) return kNegInf;
  return total + *last;
}

template <int NP, bool Skip>
void Worker::backward_log_packets(Index T, double z, bool acc, double* gamma_out) {
  constexpr Index Np = NP * kStatePacket;
  const Index N = m_->N;
  __m256d ls[NP], ln[NP], lk[NP], lb[NP], ts[NP], tn[NP], tk[NP];
  const __m256d zero = _mm256_setzero_pd(), vz = _mm256_set1_pd(z);
  load_ways<NP>(m_->log_out.data(), ls, ln, lk);
#pragma GCC unroll 8
  for (int q = 0; q < NP; ++q) ts[q] = tn[q] = tk[q] = zero;
  // tmp: log b + log beta - n of the next frame, -inf beyond N.
  alignas(32) double tmp[Np + 4];
  for (Index j = 0; j < Np + 4; ++j) tmp[j] = kNegInf;
  double* g = gamma_.data();
  {
    alignas(32) double b[Np];
    for (Index j = 0; j < Np; ++j)
      b[j] = j >= N ? kNegInf : (m_->end ? (j == N - 1 ? 0.0 : kNegInf) : 0.0);
    const double* la = arow(T - 1);
#pragma GCC unroll 8
    for (int q = 0; q < NP; ++q) {
      lb[q] = _mm256_load_pd(b + 4 * q);
      _mm256_storeu_pd(g + 4 * q, exp_nonpositive(_mm256_sub_pd(
                                      _mm256_add_pd(_mm256_loadu_pd(la + 4 * q), lb[q]), vz)));
    }
  }
  visit_log(T - 1, g, acc, gamma_out);
  for (Index t = T - 2; t >= 0; --t) {
    const double* e = erow(t + 1);
    const __m256d vn = _mm256_set1_pd(log_scale_[t + 1]);
#pragma GCC unroll 8
    for (int q = 0; q < NP; ++q)
      _mm256_store_pd(tmp + 4 * q,
                      _mm256_sub_pd(_mm256_add_pd(_mm256_loadu_pd(e + 4 * q), lb[q]), vn));
    const double* la = arow(t);
#pragma GCC unroll 8
    for (int q = 0; q < NP; ++q) {
      const __m256d s = _mm256_add_pd(ls[q], _mm256_load_pd(tmp + 4 * q));
      const __m256d n = _mm256_add_pd(ln[q], _mm256_loadu_pd(tmp + 4 * q + 1));
      const __m256d k = Skip ? _mm256_add_pd(lk[q], _mm256_loadu_pd(tmp + 4 * q + 2)) : s;
      const __m256d a = _mm256_loadu_pd(la + 4 * q);
      if (acc) {
        // The expected transitions out of state i at frame t, exp(log alpha
        // + s - z) for stay and likewise next and skip: the posterior times
        // each way's share of beta.
        __m256d ws, wn, wk;
        lb[q] = log_sum_exp3<Skip>(s, n, k, &ws, &wn, &wk);
        const __m256d post = exp_nonpositive(_mm256_sub_pd(_mm256_add_pd(a, lb[q]), vz));
        ts[q] = _mm256_fmadd_pd(post, ws, ts[q]);
        tn[q] = _mm256_fmadd_pd(post, wn, tn[q]);
        if (Skip) tk[q] = _mm256_fmadd_pd(post, wk, tk[q]);  // else it stays 0
        _mm256_storeu_pd(g + 4 * q, post);
      } else {
        lb[q] = log_sum_exp3<Skip>(s, n, k);
        _mm256_storeu_pd(g + 4 * q, exp_nonpositive(_mm256_sub_pd(_mm256_add_pd(a, lb[q]), vz)));
      }
    }
    visit_log(t, g, acc, gamma_out);
  }
  if (acc) {
    trans_.assign(static_cast<size_t>(3 * Np), 0.0);
#pragma GCC unroll 8
    for (int q = 0; q < NP; ++q) {
      _mm256_storeu_pd(trans_.data() + 4 * q, ts[q]);
      _mm256_storeu_pd(trans_.data() + Np + 4 * q, tn[q]);
      _mm256_storeu_pd(trans_.data() + 2 * Np + 4 * q, tk[q]);
    }
  }
}
template <int NP, bool Skip>
double Worker::forward_log_streaming_packets(const double* x, Index stride, Index T) {
  constexpr Index Np = NP * kStatePacket;
  const Index N = m_->N;
  __m256d ls[NP], ln[NP], lk[NP];
  load_ways<NP>(m_->log_into.data(), ls, ln, lk);
  // Two rows after kRowPad zeros (log_step_packets reads prev[-2], prev[-1]).
  alignas(32) double rows[2][kRowPad + Np] = {};
  alignas(32) double e[Np] = {};  // the frame's log b, zero beyond N
  const double* prev = nullptr;
  int cur = 0;
  // Each row less its maximum (summed in total): the values stay those of
  // one frame, whose sums keep their precision whatever |log P|.
  double total = 0.0;
  for (Index t0 = 0; t0 < T; t0 += kTile) {
    const Index c = std::min(kTile, T - t0);
    emission_tile(x + t0 * stride, stride, c);
    for (Index k = 0; k < c; ++k) {
      for (Index j = 0; j < N; ++j) e[j] = lt_[j * kTile + k];
      __m256d v[NP];
      log_step_packets<NP, Skip>(prev, e, ls, ln, lk, v);
      const double mx = packets_max<NP>(v);
      if (mx == kNegInf) return kNegInf;  // no admissible path
      const __m256d vmx = _mm256_set1_pd(mx);
      double* row = rows[cur] + kRowPad;
#pragma GCC unroll 8
      for (int q = 0; q < NP; ++q) _mm256_store_pd(row + 4 * q, _mm256_sub_pd(v[q], vmx));
      total += mx;
      prev = row;
      cur ^= 1;
    }
  }
  return total + final_log_likelihood(prev, true);
}
#else
bool Worker::log_space_packets(Index, bool, double*, double*) { return false; }
#endif  // RPDHMM_HMM_PIPELINED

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
               std::vector<Stats>* blocks, VectorXd& ll, std::vector<Recursion>* recursions) {
  const Index L = seq.count();
  ll.resize(L);
  if (recursions) recursions->assign(static_cast<size_t>(L), Recursion::kScaled);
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
      if (recursions) (*recursions)[static_cast<size_t>(l)] = workers[w].recursion();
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
