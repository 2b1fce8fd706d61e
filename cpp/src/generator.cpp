#include "rpdhmm/generator.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <random>
#include <vector>

#include "rpdhmm/check.hpp"

namespace rpdhmm {
namespace detail {
namespace {

// In-place scalar Cholesky of an n x n symmetric matrix (lower triangle of
// `a`, row-major); false when a pivot is not positive.
bool cholesky_succeeds(double* a, Index n) {
  for (Index j = 0; j < n; ++j) {
    double p = a[j * n + j];
    for (Index k = 0; k < j; ++k) p -= a[j * n + k] * a[j * n + k];
    if (!(p > 0.0)) return false;
    const double ljj = std::sqrt(p);
    a[j * n + j] = ljj;
    for (Index i = j + 1; i < n; ++i) {
      double v = a[i * n + j];
      for (Index k = 0; k < j; ++k) v -= a[i * n + k] * a[j * n + k];
      a[i * n + j] = v / ljj;
    }
  }
  return true;
}

}  // namespace

GaussianView check_gaussians(const char* function, const DeltaWindows& windows,
                             const MatrixCRef& means, const MatrixCRef& precisions,
                             PrecisionForm form, const IndexVectorCRef* state_index) {
  const bool per_state = state_index != nullptr;
  const char* a_means = per_state ? "state_means" : "means";
  const char* a_prec = per_state ? "state_precisions" : "precisions";
  const char* count = per_state ? "N" : "F";
  const Index K = windows.count();
  const Index S = means.rows(), Km = means.cols();
  RPDHMM_CHECK_ARG(S >= 1 && Km >= K && Km % K == 0, function, a_means,
                   "a " << count << " x (K m) array with " << count << " >= 1, K = " << K
                        << " windows and m >= 1",
                   "shape " << shape_str(S, Km));
  const Index m = Km / K;
  RPDHMM_CHECK_FINITE(means, function, a_means);

  if (form == PrecisionForm::kFull) {
    RPDHMM_CHECK_ARG(precisions.rows() == S * Km && precisions.cols() == Km, function, a_prec,
                     S << " blocks of " << Km << " x " << Km << " (a (" << S * Km << ", " << Km
                       << ") block column)",
                     "shape " << shape_str(precisions.rows(), precisions.cols()));
    std::vector<double> work(static_cast<size_t>(Km * Km));
    for (Index s = 0; s < S; ++s) {
      const auto blk = precisions.middleRows(s * Km, Km);
      double scale = 0.0;
      for (Index i = 0; i < Km; ++i)
        for (Index j = 0; j < Km; ++j) {
          const double v = blk(i, j);
          RPDHMM_CHECK_ARG(
              std::isfinite(v), function, a_prec, "finite values",
              "a NaN or infinite value in block " << s << " at (" << i << ", " << j << ")");
          scale = std::max(scale, std::abs(v));
          work[static_cast<size_t>(i * Km + j)] = v;
        }
      for (Index i = 0; i < Km; ++i)
        for (Index j = 0; j < i; ++j)
          RPDHMM_CHECK_ARG(std::abs(blk(i, j) - blk(j, i)) <= 1e-10 * scale, function, a_prec,
                           "symmetric blocks",
                           "block " << s << " with entries (" << i << ", " << j
                                    << ") = " << blk(i, j) << " and (" << j << ", " << i
                                    << ") = " << blk(j, i));
      RPDHMM_CHECK_ARG(cholesky_succeeds(work.data(), Km), function, a_prec,
                       "positive definite blocks (precisions are inverse covariances)",
                       "block " << s << ", which is not positive definite");
    }
  } else {
    RPDHMM_CHECK_ARG(precisions.rows() == S && precisions.cols() == Km, function, a_prec,
                     "a " << S << " x " << Km << " array of diagonal precisions",
                     "shape " << shape_str(precisions.rows(), precisions.cols()));
    for (Index s = 0; s < S; ++s)
      for (Index j = 0; j < Km; ++j) {
        const double v = precisions(s, j);
        RPDHMM_CHECK_ARG(std::isfinite(v) && v > 0.0, function, a_prec,
                         "finite diagonal precisions > 0",
                         v << " in row " << s << " at column " << j);
      }
  }

  GaussianView g;
  g.sources = S;
  g.dim = m;
  g.features = Km;
  g.form = form;
  g.means = means.data();
  g.means_stride = means.outerStride();
  g.precisions = precisions.data();
  g.precisions_stride = precisions.outerStride();
  if (per_state) {
    const IndexVectorCRef& q = *state_index;
    RPDHMM_CHECK_ARG(q.size() >= 1, function, "state_index", "at least one feature frame",
                     "an empty index");
    RPDHMM_CHECK_ARG(q.innerStride() == 1, function, "state_index", "a contiguous index",
                     "stride " << q.innerStride());
    for (Index i = 0; i < q.size(); ++i)
      RPDHMM_CHECK_ARG(q[i] >= 0 && q[i] < S, function, "state_index",
                       "state indices in [0, " << S << ")", q[i] << " at frame " << i);
    g.frames = q.size();
    g.state_index = q.data();
  } else {
    g.frames = S;
  }
  return g;
}

void throw_singular(const char* function, const GaussianView& g, Index position) {
  RPDHMM_CHECK_ARG(
      false, function, g.state_index ? "state_precisions" : "precisions",
      "windows and precisions that make W^T P W (eq. 24) positive definite, so "
      "that every position is determined (e.g. a static window with positive "
      "precision)",
      "a singular system (position " << position << " is not determined to working precision)");
}

}  // namespace detail

namespace {

template <int M>
using Block = Eigen::Matrix<double, M, M, Eigen::RowMajor>;
template <int M>
using Vec = Eigen::Matrix<double, M, 1>;

// Assembles W^T P W and W^T P mu (eq. 24) in band storage. Feature frame i
// touches positions i + a, a = 0..2L'; its window matrices are A_a = c_a (x) I_m
// with c_a[k] = w^(k)(a - L'), so its block (i + a, i + c) is
//   A_a^T P_i A_c = sum_{k,k'} c_a[k] c_c[k'] P_i^{k k'}
// and its right-hand side at i + a is sum_k c_a[k] (P_i mu_i)^k.
class Assembler {
 public:
  Assembler(const DeltaWindows& w, const detail::GaussianView& g)
      : g_(g),
        m_(g.dim),
        K_(w.count()),
        Km_(g.features),
        lp_(w.max_half_width()),
        span_(2 * lp_ + 1) {
    coef_.resize(static_cast<size_t>(span_ * K_));
    for (Index a = 0; a < span_; ++a)
      for (Index k = 0; k < K_; ++k)
        coef_[static_cast<size_t>(a * K_ + k)] = w.coefficient(k, a - lp_);
    pairs_ = span_ * (span_ + 1) / 2;
    size_ = pairs_ * m_ * m_ + span_ * m_;
    q_.resize(static_cast<size_t>(span_ * m_ * Km_));
    pmu_.resize(static_cast<size_t>(Km_));
  }

  Index bandwidth() const { return 2 * lp_; }
  Index contribution_size() const { return size_; }

  // The blocks of Gaussian s for the pairs (a, c <= a) in order, then the
  // right-hand sides h_a.
  void contribution(Index s, double* out) {
    double* h = out + pairs_ * m_ * m_;
    const double* mu = g_.mean(s);
    if (g_.form == PrecisionForm::kDiagonal) {
      const double* p = g_.precision_row(s, 0);
      double* o = out;
      for (Index a = 0; a < span_; ++a)
        for (Index c = 0; c <= a; ++c, o += m_ * m_) {
          std::fill(o, o + m_ * m_, 0.0);
          for (Index k = 0; k < K_; ++k) {
            const double f = coef(a, k) * coef(c, k);
            if (f == 0.0) continue;
            for (Index j = 0; j < m_; ++j) o[j * m_ + j] += f * p[k * m_ + j];
          }
        }
      for (Index a = 0; a < span_; ++a)
        for (Index j = 0; j < m_; ++j) {
          double v = 0.0;
          for (Index k = 0; k < K_; ++k) v += coef(a, k) * p[k * m_ + j] * mu[k * m_ + j];
          h[a * m_ + j] = v;
        }
      return;
    }
    // Full precision: P mu, then Q_a = A_a^T P (m x Km), then Q_a A_c.
    for (Index r = 0; r < Km_; ++r) {
      const double* pr = g_.precision_row(s, r);
      double v = 0.0;
      for (Index j = 0; j < Km_; ++j) v += pr[j] * mu[j];
      pmu_[static_cast<size_t>(r)] = v;
    }
    std::fill(q_.begin(), q_.end(), 0.0);
    for (Index a = 0; a < span_; ++a) {
      double* qa = q_.data() + a * m_ * Km_;
      for (Index k = 0; k < K_; ++k) {
        const double f = coef(a, k);
        if (f == 0.0) continue;
        for (Index j = 0; j < m_; ++j) {
          const double* pr = g_.precision_row(s, k * m_ + j);
          double* qrow = qa + j * Km_;
          for (Index col = 0; col < Km_; ++col) qrow[col] += f * pr[col];
        }
      }
      for (Index j = 0; j < m_; ++j) {
        double v = 0.0;
        for (Index k = 0; k < K_; ++k) v += coef(a, k) * pmu_[static_cast<size_t>(k * m_ + j)];
        h[a * m_ + j] = v;
      }
    }
    double* o = out;
    for (Index a = 0; a < span_; ++a) {
      const double* qa = q_.data() + a * m_ * Km_;
      for (Index c = 0; c <= a; ++c, o += m_ * m_) {
        std::fill(o, o + m_ * m_, 0.0);
        for (Index k = 0; k < K_; ++k) {
          const double f = coef(c, k);
          if (f == 0.0) continue;
          for (Index i = 0; i < m_; ++i)
            for (Index j = 0; j < m_; ++j) o[i * m_ + j] += f * qa[i * Km_ + k * m_ + j];
        }
      }
    }
  }

  // Add a contribution at feature frame i.
  template <int M>
  void add(const double* contrib, Index i, BlockBandedMatrix& band, double* rhs) const {
    const Index m = m_;
    const double* o = contrib;
    for (Index a = 0; a < span_; ++a)
      for (Index c = 0; c <= a; ++c, o += m * m)
        Eigen::Map<Block<M>>(band.block(i + a, a - c), m, m) += Eigen::Map<const Block<M>>(o, m, m);
    const double* h = contrib + pairs_ * m * m;
    for (Index a = 0; a < span_; ++a)
      Eigen::Map<Vec<M>>(rhs + (i + a) * m, m) += Eigen::Map<const Vec<M>>(h + a * m, m);
  }

 private:
  double coef(Index a, Index k) const { return coef_[static_cast<size_t>(a * K_ + k)]; }

  const detail::GaussianView& g_;
  Index m_, K_, Km_, lp_, span_, pairs_ = 0, size_ = 0;
  std::vector<double> coef_, q_, pmu_;
};

// Assemble, factor and forward-solve in chunks of feature frames, so that each
// block row is factored while still in cache; then back-substitute.
template <int M>
void assemble_and_solve(const char* function, const DeltaWindows& w, const detail::GaussianView& g,
                        BlockBandedMatrix& band, RowMatrixXd& x) {
  Assembler as(w, g);
  const Index m = g.dim, b = as.bandwidth(), F = g.frames, T = F + b;
  band = BlockBandedMatrix(T, m, b, false);
  x.resize(T, m);
  const Index row_size = (b + 1) * m * m;
  Index zeroed = 0;
  auto zero_until = [&](Index end) {
    if (end <= zeroed) return;
    std::memset(band.block(zeroed, 0), 0,
                sizeof(double) * static_cast<size_t>((end - zeroed) * row_size));
    std::memset(x.data() + zeroed * m, 0, sizeof(double) * static_cast<size_t>((end - zeroed) * m));
    zeroed = end;
  };

  const Index csize = as.contribution_size();
  std::vector<double> contrib;
  const bool per_state = g.state_index != nullptr;
  if (per_state) {
    contrib.resize(static_cast<size_t>(g.sources * csize));
    for (Index s = 0; s < g.sources; ++s) as.contribution(s, contrib.data() + s * csize);
  } else {
    contrib.resize(static_cast<size_t>(csize));
  }

  constexpr Index kChunk = 256;
  Index factored = 0;
  for (Index i0 = 0; i0 < F; i0 += kChunk) {
    const Index i1 = std::min(F, i0 + kChunk);
    zero_until(std::min(T, i1 + b));
    for (Index i = i0; i < i1; ++i) {
      const double* c;
      if (per_state) {
        c = contrib.data() + g.state_index[i] * csize;
      } else {
        as.contribution(i, contrib.data());
        c = contrib.data();
      }
      as.add<M>(c, i, band, x.data());
    }
    // Block row t receives its last term from feature frame t.
    const Index done = i1 == F ? T : i1;
    const Index bad = BlockBandedCholesky::factor_rows(band, factored, done);
    if (bad >= 0) detail::throw_singular(function, g, bad);
    BlockBandedCholesky::forward_rows(band, factored, done, x.data());
    factored = done;
  }
}

struct AssembleAndSolve {
  const char* function;
  const DeltaWindows& w;
  const detail::GaussianView& g;
  BlockBandedMatrix& band;
  RowMatrixXd& x;
  template <int M>
  void run() const {
    assemble_and_solve<M>(function, w, g, band, x);
  }
};

// A uniform variate in (0, 1) from the top 53 bits.
double uniform_open(std::mt19937_64& gen) {
  return (static_cast<double>(gen() >> 11) + 0.5) * (1.0 / 9007199254740992.0);
}

}  // namespace

TrajectorySystem::TrajectorySystem(const char* function, const DeltaWindows& windows,
                                   const detail::GaussianView& g) {
  BlockBandedMatrix band;
  const AssembleAndSolve job{function, windows, g, band, mean_};
  switch (g.dim) {
    case 1:
      job.run<1>();
      break;
    case 2:
      job.run<2>();
      break;
    case 3:
      job.run<3>();
      break;
    default:
      job.run<Eigen::Dynamic>();
  }
  chol_ = BlockBandedCholesky::from_factor(std::move(band));
  chol_.solve_upper_in_place(mean_.data());
}

TrajectorySystem::TrajectorySystem(const DeltaWindows& windows, const MatrixCRef& means,
                                   const MatrixCRef& precisions, PrecisionForm form)
    : TrajectorySystem("mlpg", windows,
                       detail::check_gaussians("mlpg", windows, means, precisions, form, nullptr)) {
}

TrajectorySystem::TrajectorySystem(const DeltaWindows& windows, const MatrixCRef& state_means,
                                   const MatrixCRef& state_precisions, PrecisionForm form,
                                   const IndexVectorCRef& state_index)
    : TrajectorySystem("mlpg_states", windows,
                       detail::check_gaussians("mlpg_states", windows, state_means,
                                               state_precisions, form, &state_index)) {}

RowMatrixXd TrajectorySystem::sample(Index n, std::uint64_t seed) const {
  RPDHMM_CHECK_ARG(n >= 0, "sample", "n", "a number of draws >= 0", n);
  const Index T = num_positions(), m = dim();
  RowMatrixXd out(n * T, m);
  std::mt19937_64 gen(seed);
  double* z = out.data();
  const Index size = out.size();
  constexpr double kTwoPi = 6.283185307179586476925286766559;
  for (Index i = 0; i < size; i += 2) {
    const double r = std::sqrt(-2.0 * std::log(uniform_open(gen)));
    const double theta = kTwoPi * uniform_open(gen);
    z[i] = r * std::cos(theta);
    if (i + 1 < size) z[i + 1] = r * std::sin(theta);
  }
  for (Index k = 0; k < n; ++k) {
    chol_.solve_upper_in_place(out.data() + k * T * m);
    out.middleRows(k * T, T) += mean_;
  }
  return out;
}

RowMatrixXd mlpg(const DeltaWindows& windows, const MatrixCRef& means, const MatrixCRef& precisions,
                 PrecisionForm form) {
  return TrajectorySystem(windows, means, precisions, form).mean();
}

RowMatrixXd mlpg_states(const DeltaWindows& windows, const MatrixCRef& state_means,
                        const MatrixCRef& state_precisions, PrecisionForm form,
                        const IndexVectorCRef& state_index) {
  return TrajectorySystem(windows, state_means, state_precisions, form, state_index).mean();
}

}  // namespace rpdhmm
