// rpdhmm/generator.hpp - maximum-likelihood trajectory generation (paper
// Appendix, eq. 17-24).
//
// Given a Gaussian over the feature vector xi_i at each feature frame i
// (mean mu_i, precision P_i = Sigma_i^-1, both over the K*m entries of
// [Delta^(0) x, ..., Delta^(K-1) x]), the trajectory x (T x m) that maximises
// N(W x; mu, P^-1) solves (eq. 24)
//   W^T P W x = W^T P mu,
// where W (eq. 22) is the feature operator of DeltaWindows and P is
// block-diagonal with the F blocks P_i. Feature frame i covers positions
// i .. i + 2L' (it is position t = L' + i, eq. 19-21), so T = F + 2L'.
//
// W^T P W has m x m blocks and block bandwidth 2L'. It is assembled in band
// storage (never as a dense or T m x T m matrix) and factored by the block
// LDL^T (Cholesky) factorisation of banded.hpp, interleaved block row by block row with the
// assembly: O(T L'^2 K^2 m^3) time and O(T L' m^2) memory. The same factor
// gives the trajectory covariance (W^T P W)^-1 (its diagonal blocks) and
// samples x ~ N(x_hat, (W^T P W)^-1).
//
// Means and precisions come either per feature frame or per HMM state with a
// state index q_i (eq. 9 expanded along the durations), so a trajectory of a
// million frames needs only the N state Gaussians and F indices.
#pragma once

#include <cstdint>
#include <utility>
#include <vector>

#include "rpdhmm/banded.hpp"
#include "rpdhmm/delta.hpp"
#include "rpdhmm/fwd.hpp"

namespace rpdhmm {

/// How precisions are given.
enum class PrecisionForm {
  /// A full (K m) x (K m) block per frame or state, stacked as a (count*K*m) x (K*m)
  /// block column; each block must be symmetric positive definite.
  kFull,
  /// The diagonal only: one row of K*m entries per frame or state, all > 0.
  kDiagonal,
};

namespace detail {

/// A validated, non-owning view of the generator's input (the arrays must
/// outlive it). Built by check_gaussians; shared by the banded and the CHOLMOD
/// generators.
struct GaussianView {
  Index frames = 0;    ///< F, feature frames
  Index sources = 0;   ///< number of distinct Gaussians: F (per frame) or N (states)
  Index dim = 0;       ///< m
  Index features = 0;  ///< K*m
  PrecisionForm form = PrecisionForm::kFull;
  const double* means = nullptr;
  Index means_stride = 0;
  const double* precisions = nullptr;
  Index precisions_stride = 0;
  const Index* state_index = nullptr;  ///< null for per-frame input
  /// False when check_gaussians left the full precision blocks to the
  /// consumer (`defer_blocks`): it checks each block with
  /// check_precision_blocks before its first use.
  bool blocks_checked = true;
  /// False when check_gaussians left the finite check of the means to the
  /// consumer as well (with `defer_blocks`, full per-frame input): it checks
  /// each row with check_mean_rows before its use, and all of them before
  /// raising any other error.
  bool means_checked = true;

  /// The Gaussian used at feature frame i.
  Index source(Index i) const { return state_index ? state_index[i] : i; }
  /// Mean of Gaussian s (K*m entries).
  const double* mean(Index s) const { return means + s * means_stride; }
  /// Row r of the precision of Gaussian s (full form) or its diagonal (r = 0).
  const double* precision_row(Index s, Index r) const {
    return precisions + (form == PrecisionForm::kFull ? (s * features + r) : s) * precisions_stride;
  }
};

/// Check means/precisions against the windows and return the view. With
/// `state_index` null the input is per frame (arguments 'means',
/// 'precisions'), else per state (arguments 'state_means',
/// 'state_precisions', 'state_index'). Throws std::invalid_argument naming
/// `function` and the argument on a wrong shape, a non-finite value, a
/// precision that is not symmetric positive definite (full: Cholesky per
/// block; diagonal: every entry > 0), an empty input, an index out of range,
/// a `form` that is not a PrecisionForm or sizes whose product overflows.
/// With `defer_blocks`, full precision blocks are checked for shape only and
/// `blocks_checked` is false (the one-shot per-frame solve checks each block
/// while its frame is assembled, in one pass over the input); on per-frame
/// full input the finiteness of the means is deferred too (`means_checked`).
GaussianView check_gaussians(const char* function, const DeltaWindows& windows,
                             const MatrixCRef& means, const MatrixCRef& precisions,
                             PrecisionForm form, const IndexVectorCRef* state_index,
                             bool defer_blocks = false);

/// The doubles of work check_precision_blocks needs for blocks of `features` rows.
inline Index precision_check_work(Index features) { return 2 * features * features * 8; }

/// Checks full precision blocks [begin, end) of `g` as check_gaussians does
/// (finite, symmetric, positive definite), throwing its error for the first
/// failing block. `work` holds at least precision_check_work(features) doubles.
void check_precision_blocks(const char* function, const GaussianView& g, Index begin,
                            Index end, double* work);

/// Checks that rows [begin, end) of the means of `g` are finite, with
/// check_gaussians' error for the first row that is not.
void check_mean_rows(const char* function, const GaussianView& g, Index begin, Index end);

/// The error raised when W^T P W is not positive definite to working precision.
[[noreturn]] void throw_singular(const char* function, const GaussianView& g, Index position);

/// Throws std::invalid_argument (naming the means) unless every entry of the
/// solution `x` is finite: finite input whose products P mu or whose solution
/// leave the double range is refused instead of returning inf or NaN.
void check_solution(const char* function, const GaussianView& g, const RowMatrixXd& x);

}  // namespace detail

/// Conditions on a generated trajectory (docs/constraints.md): hard
/// equalities and soft Gaussian terms on the windows of DeltaWindows applied
/// at a position (window 0, the static window, is the position itself).
///
/// - An Equality says (W^(k) x)_t[i] = value: window k at position t,
///   coordinate i. On a window with one non-zero coefficient (the static
///   window) it fixes that entry of x and is eliminated from the banded system
///   (its block row and column become the identity, the right-hand side moves
///   its known value to the neighbours): exact, and at the cost of the
///   unconstrained solve. On any other window (a velocity, say) it is met
///   after the solve by the Lagrange (KKT) correction
///   x += A^-1 C^T (C A^-1 C^T)^-1 (d - C x): one banded solve per such row.
/// - A Gaussian adds the term N(W^(k) x at t; mean, precision^-1) to the
///   likelihood of eq. 24: precision is m x m, symmetric positive
///   semi-definite (zero rows leave coordinates free), so that a soft
///   via-point on some coordinates only is a precision with a zero block.
///
/// The trajectory distribution is conditioned with the mean: covariance
/// blocks and samples are those of N(x_hat, A^-1) conditioned on the
/// equalities (zero at fixed entries), with the Gaussian terms as
/// observations. A window's support (t - L_k .. t + L_k) must lie within
/// [0, T).
struct Conditions {
  struct Equality {
    Index position = 0;    ///< t, in [0, T)
    Index window = 0;      ///< k, in [0, K)
    Index coordinate = 0;  ///< i, in [0, m)
    double value = 0.0;
  };
  struct Gaussian {
    Index position = 0;
    Index window = 0;
    Eigen::VectorXd mean;       ///< m entries
    Eigen::MatrixXd precision;  ///< m x m, symmetric positive semi-definite
  };
  /// A linear condition on one position: coefficients . x_t = value (m
  /// coefficients, not all zero). The conditions on a position (with its
  /// fixed coordinates) are turned into fixed entries of y = Q^T x_t (Q from
  /// a QR factorisation) and eliminated like them: exact, at the cost of the
  /// unconstrained solve. Half-spaces of an active set (clearance from an
  /// obstacle) are linear conditions.
  struct Linear {
    Index position = 0;
    Eigen::VectorXd coefficients;
    double value = 0.0;
    /// Optional: the term 1/2 (x_t - center)^T curvature (x_t - center)
    /// added to the objective (curvature m x m symmetric, center m entries):
    /// the second-order term of a curved condition linearised at `center` (a
    /// sequential quadratic programming step; e.g. -lambda/rho (I - n n^T)
    /// for a ball of radius rho). The system must stay positive definite.
    /// Empty: none.
    Eigen::MatrixXd curvature;
    Eigen::VectorXd center;
  };
  std::vector<Equality> equalities;
  std::vector<Gaussian> gaussians;
  std::vector<Linear> linear;

  bool empty() const { return equalities.empty() && gaussians.empty() && linear.empty(); }
};

/// A ball a generated trajectory keeps out of (TrajectorySystem::keep_clear):
/// `center` addresses the first center.size() <= m coordinates of a position
/// (a pose trajectory's obstacles live in its position space), `radius` > 0.
struct Obstacle {
  Eigen::VectorXd center;
  double radius = 0.0;
};

/// Limits of TrajectorySystem::keep_clear.
struct ClearanceOptions {
  /// Most changes of the held set, and most steps while one set is held.
  int max_rounds = 200;
  /// A set is held until no position moved more than this in a step
  /// (relative to the trajectory's largest coordinate, at least 1).
  double tolerance = 1e-9;
};

/// What TrajectorySystem::keep_clear did.
struct ClearanceReport {
  /// Banded solves in all (steps over all held sets).
  int rounds = 0;
  /// The frames held on a ball's surface at the end: (obstacle, position), sorted.
  std::vector<std::pair<Index, Index>> held;
};

/// The linear system of eq. 24 for one state sequence, assembled and factored
/// once (O(T K^2 L'^2 m^3) time, O(T L' m^2) memory); mean(), covariance_blocks()
/// and sample() then reuse the factor.
class TrajectorySystem {
 public:
  /// An empty system (no positions).
  TrajectorySystem() = default;

  /// Per-frame input: `means` F x (K m), row i the mean of xi at feature frame
  /// i (position L' + i); `precisions` F blocks of (K m) x (K m) as an
  /// (F K m) x (K m) block column (kFull) or F x (K m) (kDiagonal).
  TrajectorySystem(const DeltaWindows& windows, const MatrixCRef& means,
                   const MatrixCRef& precisions, PrecisionForm form);

  /// State-indexed input: N state means (N x K m) and precisions (N blocks or
  /// N x K m), and the state of every feature frame, `state_index` (length F,
  /// values in [0, N)). Assembly costs O(N K^2 L'^2 m^2) for the states plus
  /// O(L'^2 m^2) per frame.
  TrajectorySystem(const DeltaWindows& windows, const MatrixCRef& state_means,
                   const MatrixCRef& state_precisions, PrecisionForm form,
                   const IndexVectorCRef& state_index);

  /// State-indexed input as above, with `conditions` (see Conditions); an
  /// empty set of conditions gives the same system bit for bit. Throws
  /// std::invalid_argument (argument 'conditions') on a position, window or
  /// coordinate out of range, a window whose support leaves [0, T), a
  /// non-finite value, a precision that is not symmetric positive
  /// semi-definite, two equalities that fix one entry to different values,
  /// or equalities that are not independent (e.g. a velocity at t whose
  /// positions are all fixed).
  TrajectorySystem(const DeltaWindows& windows, const MatrixCRef& state_means,
                   const MatrixCRef& state_precisions, PrecisionForm form,
                   const IndexVectorCRef& state_index, const Conditions& conditions);

  /// The same on per-frame input.
  TrajectorySystem(const DeltaWindows& windows, const MatrixCRef& means,
                   const MatrixCRef& precisions, PrecisionForm form,
                   const Conditions& conditions);

  /// The most likely trajectory under `conditions` whose every position not
  /// fixed by them (a position with a fixed coordinate: the start, hard
  /// via-points) keeps at least each obstacle's radius from its centre
  /// (docs/constraints.md). An active set of held positions: for a given
  /// set, each held position is kept on its ball's tangent half-space
  /// n . (x_t - c) = r (a Conditions::Linear, eliminated in the band) and
  /// moved by sequential quadratic programming (Newton steps with the balls'
  /// curvature weighted by the multipliers; tangent steps where a Newton
  /// step leaves the system indefinite or keeps growing); then positions
  /// that entered a ball are added, or the held one whose multiplier is most
  /// negative is released, until neither happens. Every step is one banded
  /// solve; every iterate keeps the clearance at its held positions. The
  /// result is a local optimum (a path may pass a ball on either side); the
  /// system's covariance blocks and samples are those of the distribution
  /// conditioned on the held half-spaces. With no obstacle in the way it is
  /// the system with `conditions` alone, bit for bit.
  ///
  /// Throws std::invalid_argument (argument 'obstacles') on an obstacle with
  /// more than m coordinates, a radius that is not finite and > 0, a centre
  /// that is not finite, a fixed position inside an obstacle, or no
  /// convergence within options.max_rounds; and as the constructors do on
  /// the Gaussians and conditions.
  static TrajectorySystem keep_clear(const DeltaWindows& windows, const MatrixCRef& state_means,
                                     const MatrixCRef& state_precisions, PrecisionForm form,
                                     const IndexVectorCRef& state_index,
                                     const Conditions& conditions,
                                     const std::vector<Obstacle>& obstacles,
                                     ClearanceReport* report = nullptr,
                                     const ClearanceOptions& options = {});

  /// The same on per-frame input.
  static TrajectorySystem keep_clear(const DeltaWindows& windows, const MatrixCRef& means,
                                     const MatrixCRef& precisions, PrecisionForm form,
                                     const Conditions& conditions,
                                     const std::vector<Obstacle>& obstacles,
                                     ClearanceReport* report = nullptr,
                                     const ClearanceOptions& options = {});

  /// T = F + 2L', the number of positions.
  Index num_positions() const { return mean_.rows(); }
  /// m, the dimension of a position.
  Index dim() const { return mean_.cols(); }

  /// x_hat, the solution of eq. 24 (T x m). O(1): solved at construction.
  const RowMatrixXd& mean() const { return mean_; }

  /// The T diagonal m x m blocks of the trajectory covariance (W^T P W)^-1
  /// as a (T m) x m block column, by the selected inverse of the banded
  /// factor. O(T L'^2 m^3). Throws std::invalid_argument when a covariance
  /// leaves the double range (precisions too small).
  RowMatrixXd covariance_blocks() const;

  /// n trajectories drawn from N(x_hat, (W^T P W)^-1) as x_hat + L^-T C z
  /// with W^T P W = L D L^T, C C^T = D^-1 blockwise and z ~ N(0, I): an (n T) x m array, draw k in
  /// rows [k T, (k+1) T). Deterministic for a given seed on every platform: std::mt19937_64 and a
  /// Box-Muller transform of 53-bit uniforms. O(n T L' m^2). Needs n >= 0 and
  /// n T m within an Index (std::invalid_argument); std::bad_alloc when the
  /// draws do not fit in memory; std::invalid_argument when a draw leaves the
  /// double range.
  RowMatrixXd sample(Index n, std::uint64_t seed) const;

  /// The Lagrange multipliers lambda of the equalities met by the KKT
  /// correction (x = x_unc + A^-1 C^T lambda): those on windows with several
  /// coefficients, in their order (the linear conditions are eliminated and
  /// have none here).
  const Eigen::VectorXd& multipliers() const { return multipliers_; }

  /// The block Cholesky factor of W^T P W.
  const BlockBandedCholesky& cholesky() const { return chol_; }

 private:
  TrajectorySystem(const char* function, const DeltaWindows& windows,
                   const detail::GaussianView& g, const Conditions* conditions);
  static TrajectorySystem keep_clear_impl(const char* function, const DeltaWindows& windows,
                                          const detail::GaussianView& g,
                                          const Conditions& conditions,
                                          const std::vector<Obstacle>& obstacles,
                                          ClearanceReport* report,
                                          const ClearanceOptions& options);
  // A x - b of eq. 24 with the Gaussian conditions at the mean x, minus
  // C^T lambda of the KKT equalities, at `positions` (T x m; the rows of
  // other positions hold partial sums).
  RowMatrixXd residual(const DeltaWindows& windows, const detail::GaussianView& g,
                       const Conditions& conditions, const std::vector<Index>& positions) const;
  void to_world(double* x) const;   // y -> x at the turned positions (n T m buffer of one draw)
  void to_turned(double* x) const;  // x -> y
  BlockBandedCholesky chol_;
  RowMatrixXd mean_;
  // Conditioned systems: the flat indices t m + i of the fixed entries, and
  // for the equalities met by the KKT correction G = A^-1 C^T ((T m) x r)
  // and the Cholesky factor of C A^-1 C^T (r x r, lower).
  // x_t = Q y_t at positions with linear conditions (the system is solved in y)
  std::vector<std::pair<Index, RowMatrixXd>> turns_;
  std::vector<Index> fixed_;
  RowMatrixXd kkt_g_;
  Eigen::MatrixXd kkt_l_;
  Eigen::VectorXd multipliers_;
  std::vector<std::vector<std::pair<Index, double>>> kkt_rows_;  // C's rows: (flat, coef)
};

/// One-shot eq. 24 with per-frame input (see TrajectorySystem): x_hat, T x m.
RowMatrixXd mlpg(const DeltaWindows& windows, const MatrixCRef& means, const MatrixCRef& precisions,
                 PrecisionForm form);

/// One-shot eq. 24 with state-indexed input (see TrajectorySystem): x_hat, T x m.
RowMatrixXd mlpg_states(const DeltaWindows& windows, const MatrixCRef& state_means,
                        const MatrixCRef& state_precisions, PrecisionForm form,
                        const IndexVectorCRef& state_index);

}  // namespace rpdhmm
